#include "pipeline/eval/map_frame.h"

#include <Eigen/SVD>
#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "pipeline/core/association.h"
#include "pipeline/core/error.h"
#include "pipeline/core/rigid.h"

namespace recon {

namespace {

std::vector<StampedPose> Sorted(std::vector<StampedPose> v) {
  std::sort(v.begin(), v.end(), [](const StampedPose& a, const StampedPose& b) { return a.t < b.t; });
  return v;
}

std::vector<std::pair<size_t, size_t>> Pairs(const std::vector<StampedPose>& est, const std::vector<StampedPose>& gt,
                                             double max_dt) {
  std::vector<double> te, tg;
  for (const StampedPose& p : est) te.push_back(p.t);
  for (const StampedPose& p : gt) tg.push_back(p.t);
  return AssociateByTime(te, tg, max_dt);
}

}  // namespace

Similarity AlignPoses(const std::vector<StampedPose>& groundtruth_in, const std::vector<StampedPose>& estimate_in,
                      double max_dt, double view_distance_m) {
  const std::vector<StampedPose> gt = Sorted(groundtruth_in), est = Sorted(estimate_in);
  const auto pairs = Pairs(est, gt, max_dt);
  if (pairs.size() < 3)
    throw InputError(fmt::format("{} pose(s) associate with the ground truth within {} s; 3 are needed", pairs.size(),
                                 max_dt));
  Eigen::Vector3d me = Eigen::Vector3d::Zero(), mg = Eigen::Vector3d::Zero();
  for (const auto& [e, g] : pairs) me += est[e].world_from_cam.translation(), mg += gt[g].world_from_cam.translation();
  me /= static_cast<double>(pairs.size());
  mg /= static_cast<double>(pairs.size());
  Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
  const double w = view_distance_m * view_distance_m;
  for (const auto& [e, g] : pairs) {
    H += (gt[g].world_from_cam.translation() - mg) * (est[e].world_from_cam.translation() - me).transpose();
    H += w * gt[g].world_from_cam.linear() * est[e].world_from_cam.linear().transpose();
  }
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  if ((svd.matrixU() * svd.matrixV().transpose()).determinant() < 0) D(2, 2) = -1;
  Similarity s;
  s.rotation = svd.matrixU() * D * svd.matrixV().transpose();
  s.translation = mg - s.rotation * me;
  return s;
}

nlohmann::json ErrorsInFrame(const std::vector<StampedPose>& groundtruth_in, const std::vector<StampedPose>& estimate_in,
                             const Similarity& a, double max_dt) {
  const std::vector<StampedPose> gt = Sorted(groundtruth_in), est = Sorted(estimate_in);
  std::vector<double> trans, rot;
  for (const auto& [e, g] : Pairs(est, gt, max_dt)) {
    const Eigen::Vector3d p = a.scale * (a.rotation * est[e].world_from_cam.translation()) + a.translation;
    trans.push_back((gt[g].world_from_cam.translation() - p).norm());
    rot.push_back(RotationDeg(Eigen::Matrix3d(gt[g].world_from_cam.linear().transpose() * a.rotation * est[e].world_from_cam.linear())));
  }
  const ErrorStats t = ComputeErrorStats(trans), r = ComputeErrorStats(rot);
  return {{"associated", t.count}, {"rmse_m", t.rmse}, {"median_m", t.median}, {"max_m", t.max},
          {"median_rotation_deg", r.median}};
}

}  // namespace recon
