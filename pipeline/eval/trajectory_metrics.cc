#include "pipeline/eval/trajectory_metrics.h"

#include <fmt/format.h>

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>

#include "pipeline/core/error.h"
#include "pipeline/eval/interpolate.h"

namespace recon {

void EvalOptions::Describe(OptionVisitor& v) {
  v.Field("max_dt", &max_dt, Range(0, 1).Doc("association tolerance |t_est - t_gt|, s"));
  v.Field("rpe_delta", &rpe_delta, Range(1e-3, 1e6).Doc("RPE time step between the poses of a pair, s"));
  v.Field("sim3", &sim3, Any().Doc("also estimate a scale when aligning (monocular estimates)"));
  v.Field("pair_tolerance_m", &pair_tolerance_m, Range(0, 10).Doc("registered pairs within this of ground truth are good, m"));
  v.Field("pair_tolerance_deg", &pair_tolerance_deg, Range(0, 180).Doc("and within this, degrees"));
}

void EvalOptions::Check() const {
  CheckSpecs(*this);
}

Similarity UmeyamaAlignment(const Eigen::Matrix3Xd& src, const Eigen::Matrix3Xd& dst, bool with_scale) {
  const double n = static_cast<double>(src.cols());
  const Eigen::Vector3d mu_s = src.rowwise().mean();
  const Eigen::Vector3d mu_d = dst.rowwise().mean();
  const Eigen::Matrix3Xd xs = src.colwise() - mu_s;
  const Eigen::Matrix3Xd xd = dst.colwise() - mu_d;
  const Eigen::Matrix3d cov = xd * xs.transpose() / n;  // Σ_xy, eq. 38
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(cov, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Matrix3d& u = svd.matrixU();
  const Eigen::Matrix3d& v = svd.matrixV();
  Eigen::Vector3d s_diag(1, 1, 1);  // S of eq. 39: reflect the weakest axis when det(U)det(V) < 0
  if (u.determinant() * v.determinant() < 0) s_diag(2) = -1;
  Similarity out;
  out.rotation = u * s_diag.asDiagonal() * v.transpose();                // eq. 40
  if (with_scale) {
    const double var_s = xs.squaredNorm() / n;                           // σ_x², eq. 36
    out.scale = svd.singularValues().dot(s_diag) / var_s;                // eq. 42
  }
  out.translation = mu_d - out.scale * out.rotation * mu_s;              // eq. 41
  return out;
}

ErrorStats ComputeErrorStats(std::vector<double> e) {
  ErrorStats s;
  s.count = e.size();
  if (e.empty()) return s;
  const double n = static_cast<double>(e.size());
  double sum = 0, sum_sq = 0;
  for (double x : e) {
    sum += x;
    sum_sq += x * x;
  }
  s.mean = sum / n;
  s.rmse = std::sqrt(sum_sq / n);
  double var = 0;  // two-pass population variance, as np.std
  for (double x : e) var += (x - s.mean) * (x - s.mean);
  s.std = std::sqrt(var / n);
  std::sort(e.begin(), e.end());
  s.min = e.front();
  s.max = e.back();
  const size_t mid = e.size() / 2;
  s.median = e.size() % 2 == 1 ? e[mid] : 0.5 * (e[mid - 1] + e[mid]);
  return s;
}

namespace {

// RPE over the associated poses (TUM definition, E = (Q_i⁻¹ Q_j)⁻¹ (P_i⁻¹ P_j)), with trajeval.py's
// pair rule: j is the pose nearest in time to t_i + Δ; stop at the first i whose t_i + Δ lies past
// the last pose; skip pairs with j <= i. The estimate's relative translation is scaled by `scale`.
void ComputeRpe(const std::vector<double>& times, const std::vector<Eigen::Isometry3d>& est,
                const std::vector<Eigen::Isometry3d>& gt, double delta, double scale, TrajectoryMetrics* m) {
  constexpr double kDegPerRad = 180.0 / M_PI;
  std::vector<double> trans, rot;
  for (size_t i = 0; i < times.size(); ++i) {
    size_t j = static_cast<size_t>(std::lower_bound(times.begin(), times.end(), times[i] + delta) - times.begin());
    if (j >= times.size()) break;
    if (j > 0 && std::abs(times[j - 1] - times[i] - delta) < std::abs(times[j] - times[i] - delta)) --j;
    if (j <= i) continue;
    const Eigen::Isometry3d dg = gt[i].inverse() * gt[j];
    Eigen::Isometry3d de = est[i].inverse() * est[j];
    de.translation() *= scale;
    const Eigen::Isometry3d err = dg.inverse() * de;
    trans.push_back(err.translation().norm());
    // The angle from the trace, clamped as trajeval.py does (precision ~1e-6 deg near zero).
    const double c = std::clamp((err.linear().trace() - 1.0) / 2.0, -1.0, 1.0);
    rot.push_back(std::acos(c) * kDegPerRad);
  }
  if (!trans.empty()) {
    m->rpe_trans_m = ComputeErrorStats(std::move(trans));
    m->rpe_rot_deg = ComputeErrorStats(std::move(rot));
  }
}

// Sorts by timestamp. Two poses at one timestamp are an error: which of them associates would
// depend on the sort algorithm (trajeval.py's numpy quicksort is not stable), so results would be
// arbitrary.
std::vector<StampedPose> SortedByTime(std::vector<StampedPose> poses, const char* what) {
  std::sort(poses.begin(), poses.end(), [](const StampedPose& a, const StampedPose& b) { return a.t < b.t; });
  for (size_t i = 1; i < poses.size(); ++i)
    if (poses[i].t == poses[i - 1].t)
      throw InputError(fmt::format("{}: two poses have the timestamp {:.6f} s (duplicated timestamps make the "
                                   "association ambiguous)",
                                   what, poses[i].t));
  return poses;
}

std::vector<double> Times(const std::vector<StampedPose>& poses) {
  std::vector<double> t;
  t.reserve(poses.size());
  for (const StampedPose& p : poses) t.push_back(p.t);
  return t;
}

}  // namespace

TrajectoryMetrics EvaluateTrajectory(const std::vector<StampedPose>& groundtruth,
                                     const std::vector<StampedPose>& estimate, const EvalOptions& options) {
  options.Check();
  const std::vector<StampedPose> gt = SortedByTime(groundtruth, "ground truth");
  const std::vector<StampedPose> est = SortedByTime(estimate, "estimate");
  const std::vector<std::pair<size_t, size_t>> pairs = AssociateByTime(Times(est), Times(gt), options.max_dt);
  if (pairs.size() < 3)
    throw InputError(fmt::format(
        "only {} estimate poses associate with ground truth within max_dt {} s (need at least 3; the estimate "
        "has {} poses, the ground truth {})",
        pairs.size(), options.max_dt, est.size(), gt.size()));

  TrajectoryMetrics m;
  m.associated = pairs.size();
  m.estimate_poses = est.size();
  m.groundtruth_poses = gt.size();
  m.max_dt_s = options.max_dt;
  m.rpe_delta_s = options.rpe_delta;
  m.sim3 = options.sim3;

  const Eigen::Index n = static_cast<Eigen::Index>(pairs.size());
  Eigen::Matrix3Xd p(3, n), q(3, n);
  std::vector<double> times;
  std::vector<Eigen::Isometry3d> est_poses, gt_poses;
  for (Eigen::Index k = 0; k < n; ++k) {
    const StampedPose& e = est[pairs[static_cast<size_t>(k)].first];
    const StampedPose& g = gt[pairs[static_cast<size_t>(k)].second];
    p.col(k) = e.world_from_cam.translation();
    q.col(k) = g.world_from_cam.translation();
    times.push_back(e.t);
    est_poses.push_back(e.world_from_cam);
    gt_poses.push_back(g.world_from_cam);
  }
  const Eigen::Vector3d spread = (p.colwise() - p.rowwise().mean()).rowwise().squaredNorm();
  if (options.sim3 && spread.sum() == 0)
    throw InputError("all associated estimate positions are identical: the Sim3 scale is undefined");

  const Similarity sim = UmeyamaAlignment(p, q, options.sim3);
  m.scale = sim.scale;
  m.gt_from_est.linear() = sim.rotation;
  m.gt_from_est.translation() = sim.translation;

  std::vector<double> ate;
  ate.reserve(pairs.size());
  for (Eigen::Index k = 0; k < n; ++k) {
    const Eigen::Vector3d aligned = sim.scale * (sim.rotation * p.col(k)) + sim.translation;
    ate.push_back((aligned - q.col(k)).norm());
    m.ate_per_pose.push_back({times[static_cast<size_t>(k)], ate.back()});
  }
  m.ate_m = ComputeErrorStats(std::move(ate));
  ComputeRpe(times, est_poses, gt_poses, options.rpe_delta, sim.scale, &m);
  return m;
}

StepErrorSplit OneFrameErrorSplit(const std::vector<StampedPose>& groundtruth, const std::vector<StampedPose>& estimate,
                                  const std::vector<double>& keyframe_times, double max_gap, double max_dt) {
  const auto by_time = [](const StampedPose& a, const StampedPose& b) { return a.t < b.t; };
  std::vector<StampedPose> gt = groundtruth, est = estimate;
  std::sort(gt.begin(), gt.end(), by_time);
  std::sort(est.begin(), est.end(), by_time);
  std::vector<double> keyframes = keyframe_times;
  std::sort(keyframes.begin(), keyframes.end());
  // Interpolated where the ground truth is dense, else its pose at the same time (within max_dt).
  const auto truth = [&](double t) -> std::optional<Eigen::Isometry3d> {
    if (auto p = InterpolatePose(gt, t, max_gap)) return p;
    const auto it = std::lower_bound(gt.begin(), gt.end(), t, [](const StampedPose& g, double v) { return g.t < v; });
    for (auto c : {it, it == gt.begin() ? it : it - 1})
      if (c != gt.end() && std::abs(c->t - t) <= max_dt) return c->world_from_cam;
    return std::nullopt;
  };
  std::vector<double> at, other;
  for (size_t k = 1; k < est.size(); ++k) {
    const auto a = truth(est[k - 1].t), b = truth(est[k].t);
    if (!a || !b) continue;
    const Eigen::Isometry3d gt_step = a->inverse() * *b;
    const Eigen::Isometry3d est_step = est[k - 1].world_from_cam.inverse() * est[k].world_from_cam;
    const double e = (gt_step.inverse() * est_step).translation().norm();
    const bool keyframe = std::binary_search(keyframes.begin(), keyframes.end(), est[k].t);
    (keyframe ? at : other).push_back(e);
  }
  StepErrorSplit out;
  if (!at.empty()) out.at_keyframes = ComputeErrorStats(std::move(at));
  if (!other.empty()) out.elsewhere = ComputeErrorStats(std::move(other));
  return out;
}

}  // namespace recon
