// AlignPoses: the rigid alignment from positions and orientations, and ErrorsInFrame under a given one.
#include "pipeline/eval/map_frame.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace recon {
namespace {

Eigen::Isometry3d Pose(const Eigen::Vector3d& p, const Eigen::Vector3d& axis_angle) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  if (axis_angle.norm() > 0) T.linear() = Eigen::AngleAxisd(axis_angle.norm(), axis_angle.normalized()).toRotationMatrix();
  T.translation() = p;
  return T;
}

// A sweep along a straight line (the case positions alone cannot align: any rotation about the line
// fits them), with orientations that turn: the alignment is recovered exactly.
TEST(AlignPoses, RecoversTheTransformOfAStraightSweepFromItsOrientations) {
  const Eigen::Isometry3d gt_from_est = Pose({0.3, -1.2, 0.8}, {0.2, -0.5, 1.1});
  std::vector<StampedPose> est, gt;
  for (int k = 0; k < 40; ++k) {
    const Eigen::Isometry3d e = Pose({0.05 * k, 0, 0}, {0, 0.02 * k, 0.01 * k});
    est.push_back({1.0 + 0.1 * k, e});
    gt.push_back({1.0 + 0.1 * k, gt_from_est * e});
  }
  const Similarity s = AlignPoses(gt, est, 0.02, 1.0);
  EXPECT_LT((s.rotation - gt_from_est.linear()).norm(), 1e-9);
  EXPECT_LT((s.translation - gt_from_est.translation()).norm(), 1e-9);
  const nlohmann::json e = ErrorsInFrame(gt, est, s, 0.02);
  EXPECT_EQ(e["associated"].get<int>(), 40);
  EXPECT_LT(e["rmse_m"].get<double>(), 1e-9);
  EXPECT_LT(e["median_rotation_deg"].get<double>(), 1e-5);
}

// With noise, the alignment is the least-squares one: its errors are no larger than the noise.
TEST(AlignPoses, WithNoiseTheErrorsStayAtTheNoiseLevel) {
  std::mt19937 rng(3);
  std::normal_distribution<double> n(0, 0.003);
  const Eigen::Isometry3d gt_from_est = Pose({1, 2, 3}, {0, 0, 2.0});
  std::vector<StampedPose> est, gt;
  for (int k = 0; k < 200; ++k) {
    const double a = 0.03 * k;
    const Eigen::Isometry3d e = Pose({std::cos(a), std::sin(a), 0.1 * std::sin(3 * a)}, {0, 0, a});
    est.push_back({0.05 * k, e});
    const Eigen::Isometry3d noisy = Pose({n(rng), n(rng), n(rng)}, {n(rng), n(rng), n(rng)});
    gt.push_back({0.05 * k, gt_from_est * e * noisy});
  }
  const Similarity s = AlignPoses(gt, est, 0.02, 1.0);
  const nlohmann::json e = ErrorsInFrame(gt, est, s, 0.02);
  EXPECT_LT(e["rmse_m"].get<double>(), 0.003 * std::sqrt(3.0) * 1.2);
  EXPECT_LT(e["median_rotation_deg"].get<double>(), 0.003 * std::sqrt(3.0) * 180 / M_PI * 1.5);
  EXPECT_LT(Eigen::AngleAxisd(s.rotation.transpose() * gt_from_est.linear()).angle(), 0.002);
}

TEST(AlignPoses, FewerThanThreeAssociatedPosesIsAnInputError) {
  std::vector<StampedPose> est{{0.0, Eigen::Isometry3d::Identity()}, {1.0, Eigen::Isometry3d::Identity()}};
  std::vector<StampedPose> gt{{0.0, Eigen::Isometry3d::Identity()}, {5.0, Eigen::Isometry3d::Identity()}};
  EXPECT_THROW(AlignPoses(gt, est, 0.02, 1.0), std::exception);
}

}  // namespace
}  // namespace recon
