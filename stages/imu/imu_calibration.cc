// Windowed gyro-bias and gravity estimation from VO (equations in imu_calibration.h).
#include "stages/imu/imu_calibration.h"

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <stdexcept>

namespace recon {

void ImuCalibrationOptions::Describe(OptionVisitor& v) {
  v.Field("window", &window,
          Range(0.1, 3600).Doc("s, length of one calibration window (the gyro bias must show; it drifts)"));
  v.Field("min_pairs", &min_pairs, AtLeast(1).Doc("reliable frame pairs a window needs for an estimate"));
  v.Field("max_span", &max_span, Range(0.01, 60).Doc("s, longest chain of pairs in one gyro-bias residual"));
  v.Field("vo_rotation_sigma_deg", &vo_rotation_sigma_deg, Range(1e-6, 90).Doc("deg, VO rotation noise per pose"));
  v.Field("vo_position_sigma", &vo_position_sigma, Range(1e-9, 10).Doc("m, VO position noise per pose"));
  v.Field("max_rotation_residual_deg", &max_rotation_residual_deg,
          Range(1e-6, 180).Doc("deg, gyro-bias residual beyond which a span is dropped and the fit redone"));
  v.Field("gravity_magnitude", &gravity_magnitude,
          Range(0, 100).Doc("m/s^2, |g| imposed on the estimate; 0 = keep the estimated norm"));
}

void ImuCalibrationOptions::Check() const {
  CheckSpecs(*this);
}

namespace {

constexpr double kDegToRad = 3.14159265358979323846 / 180;

Eigen::Vector3d LogSO3(const Eigen::Matrix3d& R) {
  const Eigen::AngleAxisd aa(R);
  return aa.angle() * aa.axis();
}

bool Covers(const std::vector<ImuSample>& s, double t0, double t1) {
  return !s.empty() && s.front().t <= t0 && s.back().t >= t1;
}

// Without a gyro: each sample's rate := the VO rotation rate of the frame pair holding it (IMU frame).
std::vector<ImuSample> WithVoRates(std::vector<ImuSample> imu, const std::vector<StampedPose>& poses,
                                   const Eigen::Matrix3d& R_cb) {
  size_t k = 0;
  for (ImuSample& s : imu) {
    while (k + 1 < poses.size() && poses[k + 1].t <= s.t) ++k;
    s.gyro.setZero();
    if (k + 1 >= poses.size() || s.t < poses[k].t) continue;
    const double dt = poses[k + 1].t - poses[k].t;
    const Eigen::Matrix3d R_c = poses[k].world_from_cam.linear().transpose() * poses[k + 1].world_from_cam.linear();
    if (dt > 0) s.gyro = LogSO3(R_cb.transpose() * R_c * R_cb) / dt;
  }
  return imu;
}

ImuDelta Integrate(const std::vector<ImuSample>& imu, double t0, double t1, const Eigen::Vector3d& bg,
                   const Eigen::Vector3d& ba, const ImuNoise& noise) {
  Preintegration p(bg, ba, noise);
  p.Integrate(imu, t0, t1);
  return p.Delta();
}

// One gyro-bias residual: frames a..b (a chain of reliable pairs).
struct Span {
  size_t a, b;
};

// Gauss-Newton on the spans for b_g (eq. 44), dropping spans beyond the residual gate once.
void EstimateGyroBias(const ImuCalibrationInput& in, const std::vector<ImuSample>& imu,
                      const std::vector<Span>& spans, const ImuCalibrationOptions& o, ImuCalibration& out) {
  const Eigen::Matrix3d R_cb = in.cam_from_imu.linear();
  const double vo_var = 2 * std::pow(o.vo_rotation_sigma_deg * kDegToRad, 2);  // both ends of a span
  std::vector<bool> used(spans.size(), true);
  Eigen::Vector3d bg = Eigen::Vector3d::Zero();
  Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
  Eigen::Vector3d g = Eigen::Vector3d::Zero();
  std::vector<double> residual_deg(spans.size(), 0);
  // Normal equations H db = g at bg over the used spans; residuals of every span.
  const auto evaluate = [&] {
    H.setZero();
    g.setZero();
    for (size_t s = 0; s < spans.size(); ++s) {
      const StampedPose& pa = in.poses[spans[s].a];
      const StampedPose& pb = in.poses[spans[s].b];
      const ImuDelta d = Integrate(imu, pa.t, pb.t, bg, in.accel_bias, in.noise);
      const Eigen::Matrix3d R_vo =
          R_cb.transpose() * pa.world_from_cam.linear().transpose() * pb.world_from_cam.linear() * R_cb;
      const Eigen::Vector3d r = LogSO3(d.dR.transpose() * R_vo);
      residual_deg[s] = r.norm() / kDegToRad;
      if (!used[s]) continue;
      const Eigen::Matrix3d W =
          (d.covariance.topLeftCorner<3, 3>() + vo_var * Eigen::Matrix3d::Identity()).inverse();
      H += d.dR_dbg.transpose() * W * d.dR_dbg;
      g += d.dR_dbg.transpose() * W * r;
    }
  };
  // Two Gauss-Newton updates (the model is nearly linear in b_g), then gate once and refit.
  const auto refine = [&] {
    for (int iteration = 0; iteration < 2; ++iteration) {
      evaluate();
      if (std::count(used.begin(), used.end(), true) == 0) return;
      bg += H.ldlt().solve(g);
    }
    evaluate();
  };
  refine();
  bool dropped = false;
  for (size_t s = 0; s < spans.size(); ++s)
    if (used[s] && residual_deg[s] > o.max_rotation_residual_deg) {
      used[s] = false;
      dropped = true;
    }
  if (dropped) refine();
  out.spans_used = static_cast<int>(std::count(used.begin(), used.end(), true));
  out.spans_dropped = static_cast<int>(spans.size()) - out.spans_used;
  if (out.spans_used == 0) {
    out.reason = "no gyro-bias span within max_rotation_residual_deg";
    return;
  }
  double sum_sq = 0;
  for (size_t s = 0; s < spans.size(); ++s)
    if (used[s]) sum_sq += residual_deg[s] * residual_deg[s];
  out.rotation_rms_deg = std::sqrt(sum_sq / out.spans_used);
  out.gyro_bias = bg;
  out.gyro_bias_covariance = H.inverse();
  out.gyro_ok = true;
}

// Linear least squares for (v_frames, g) from the pairs (eq. 26 solved for j, see the header); then g scaled to
// gravity_magnitude and the velocities refit with g fixed.
void EstimateGravity(const ImuCalibrationInput& in, const std::vector<ImuSample>& imu,
                     const std::vector<size_t>& pairs, const Eigen::Vector3d& bg, const ImuCalibrationOptions& o,
                     ImuCalibration& out) {
  std::map<size_t, int> slot;  // frame index -> velocity unknown
  for (size_t k : pairs) {
    slot.emplace(k, 0);
    slot.emplace(k + 1, 0);
  }
  int n = 0;
  for (auto& e : slot) e.second = n++;
  const int cols = 3 * n + 3, rows = 6 * static_cast<int>(pairs.size());
  Eigen::MatrixXd A = Eigen::MatrixXd::Zero(rows, cols);
  Eigen::VectorXd b = Eigen::VectorXd::Zero(rows);
  const double rot_var = std::pow(o.vo_rotation_sigma_deg * kDegToRad, 2);
  int row = 0;
  for (size_t k : pairs) {
    const Eigen::Isometry3d wi = in.poses[k].world_from_cam * in.cam_from_imu;
    const Eigen::Isometry3d wj = in.poses[k + 1].world_from_cam * in.cam_from_imu;
    const ImuDelta d = Integrate(imu, in.poses[k].t, in.poses[k + 1].t, bg, in.accel_bias, in.noise);
    const double dt = d.dt;
    const int ci = 3 * slot[k], cj = 3 * slot[k + 1], cg = 3 * n;
    const Eigen::Matrix3d I = Eigen::Matrix3d::Identity();
    // Row weights 1/sigma: VO position noise of both ends plus the preintegration noise.
    const double sp = std::sqrt(2 * o.vo_position_sigma * o.vo_position_sigma +
                                d.covariance.block<3, 3>(6, 6).trace() / 3 + rot_var * d.dp.squaredNorm());
    const double sv = std::sqrt(d.covariance.block<3, 3>(3, 3).trace() / 3 + rot_var * d.dv.squaredNorm() + 1e-8);
    A.block<3, 3>(row, ci) = dt * I / sp;
    A.block<3, 3>(row, cg) = 0.5 * dt * dt * I / sp;
    b.segment<3>(row) = (wj.translation() - wi.translation() - wi.linear() * d.dp) / sp;
    row += 3;
    A.block<3, 3>(row, ci) = -I / sv;
    A.block<3, 3>(row, cj) = I / sv;
    A.block<3, 3>(row, cg) = -dt * I / sv;
    b.segment<3>(row) = wi.linear() * d.dv / sv;
    row += 3;
  }
  const Eigen::VectorXd x = (A.transpose() * A).ldlt().solve(A.transpose() * b);
  Eigen::Vector3d g = x.tail<3>();
  Eigen::VectorXd v = x.head(3 * n);
  out.gravity_norm_estimated = g.norm();
  if (!std::isfinite(g.norm()) || g.norm() < 1e-6) {
    out.reason = "gravity fit degenerate";
    return;
  }
  if (o.gravity_magnitude > 0) {
    if (std::abs(g.norm() - o.gravity_magnitude) > 0.3 * o.gravity_magnitude) {
      out.reason =
          fmt::format("estimated |g| = {:.2f} m/s^2, expected {:.2f}: poor fit", g.norm(), o.gravity_magnitude);
      return;
    }
    g *= o.gravity_magnitude / g.norm();
    const Eigen::MatrixXd Av = A.leftCols(3 * n);
    const Eigen::VectorXd bv = b - A.rightCols<3>() * g;
    v = (Av.transpose() * Av).ldlt().solve(Av.transpose() * bv);
  }
  out.gravity_world = g;
  out.gravity_ok = true;
  // IMU-origin velocities to camera velocities: v_c = v_b + R_wb (w x r), r the camera in the IMU frame.
  const Eigen::Vector3d r = in.cam_from_imu.inverse().translation();
  for (const auto& [frame, s] : slot) {
    const StampedPose& p = in.poses[frame];
    const Eigen::Matrix3d R_wb = p.world_from_cam.linear() * in.cam_from_imu.linear();
    const Eigen::Vector3d w = Integrate(imu, p.t, p.t, bg, in.accel_bias, in.noise).omega_begin;
    out.velocities.push_back({p.t, v.segment<3>(3 * s) + R_wb * w.cross(r)});
  }
}

// Chains of consecutive reliable pairs cut into spans of at most max_span seconds.
std::vector<Span> SpansOf(const std::vector<size_t>& pairs, const std::vector<StampedPose>& poses, double max_span) {
  std::vector<Span> spans;
  for (size_t k : pairs) {
    const bool extend = !spans.empty() && spans.back().b == k && poses[k + 1].t - poses[spans.back().a].t <= max_span;
    if (extend) {
      spans.back().b = k + 1;
    } else {
      spans.push_back({k, k + 1});
    }
  }
  return spans;
}

}  // namespace

ImuCalibrationTrack CalibrateImu(const ImuCalibrationInput& in, const ImuCalibrationOptions& o) {
  o.Check();
  in.noise.Check();
  ImuCalibrationTrack track;
  if (in.poses.size() < 2) return track;
  if (in.reliable.size() + 1 != in.poses.size())
    throw std::invalid_argument(fmt::format("CalibrateImu: {} reliability flags for {} poses (expected {})",
                                            in.reliable.size(), in.poses.size(), in.poses.size() - 1));
  const std::vector<ImuSample> imu =
      in.has_gyro ? in.imu : WithVoRates(in.imu, in.poses, in.cam_from_imu.linear());
  const double start = in.poses.front().t, end = in.poses.back().t;
  const int count = std::max(1, static_cast<int>(std::ceil((end - start) / o.window - 1e-9)));
  size_t k = 0;  // next pair
  for (int w = 0; w < count; ++w) {
    ImuCalibration c;
    c.t_begin = start + w * o.window;
    c.t_end = w + 1 == count ? std::max(end, c.t_begin + o.window) : start + (w + 1) * o.window;
    std::vector<size_t> pairs;
    for (; k + 1 < in.poses.size() && (in.poses[k].t < c.t_end || w + 1 == count); ++k)
      if (in.reliable[k] && Covers(imu, in.poses[k].t, in.poses[k + 1].t) && in.poses[k + 1].t > in.poses[k].t)
        pairs.push_back(k);
    c.pairs = static_cast<int>(pairs.size());
    if (c.pairs < o.min_pairs) {
      c.reason = fmt::format("{} reliable pairs with IMU coverage, fewer than min_pairs = {}", c.pairs, o.min_pairs);
    } else {
      if (in.has_gyro) {
        EstimateGyroBias(in, imu, SpansOf(pairs, in.poses, o.max_span), o, c);
      } else {
        c.reason = "no gyro: bias not estimated";
      }
      EstimateGravity(in, imu, pairs, c.gyro_bias, o, c);
    }
    track.windows.push_back(std::move(c));
  }
  return track;
}

ImuCalibration ImuCalibrationTrack::CalibrationAt(double t) const {
  if (windows.empty()) return ImuCalibration();
  const auto distance = [t](const ImuCalibration& c) {
    return t < c.t_begin ? c.t_begin - t : (t >= c.t_end ? t - c.t_end : 0.0);
  };
  const auto nearest = [&](bool (*has)(const ImuCalibration&)) -> const ImuCalibration* {
    const ImuCalibration* best = nullptr;
    for (const ImuCalibration& c : windows)
      if (has(c) && (!best || distance(c) < distance(*best))) best = &c;
    return best;
  };
  size_t here = 0;
  while (here + 1 < windows.size() && t >= windows[here].t_end) ++here;
  ImuCalibration out = windows[here];
  // A part this window lacks comes from the nearest window that has it.
  if (!out.gyro_ok) {
    if (const ImuCalibration* g = nearest([](const ImuCalibration& c) { return c.gyro_ok; })) {
      out.gyro_ok = true;
      out.gyro_bias = g->gyro_bias;
      out.gyro_bias_covariance = g->gyro_bias_covariance;
      out.reason += fmt::format("{}gyro bias from the window at {:.2f} s", out.reason.empty() ? "" : "; ", g->t_begin);
    }
  }
  if (!out.gravity_ok) {
    if (const ImuCalibration* g = nearest([](const ImuCalibration& c) { return c.gravity_ok; })) {
      out.gravity_ok = true;
      out.gravity_world = g->gravity_world;
      out.gravity_norm_estimated = g->gravity_norm_estimated;
      out.reason += fmt::format("{}gravity from the window at {:.2f} s", out.reason.empty() ? "" : "; ", g->t_begin);
    }
  }
  return out;
}

}  // namespace recon
