// SE(3) exp / log and the re-anchoring of frames to corrected keyframes.
#include <gtest/gtest.h>

#include "pipeline/core/rigid.h"
#include "stages/optimisation/anchoring.h"

namespace recon {
namespace {

TEST(Se3Test, ExpAndLogAreInverse) {
  for (double angle : {0.0, 1e-7, 1e-3, 0.5, 2.5}) {
    Eigen::Matrix<double, 6, 1> xi;
    xi << 0.3, -0.2, 0.1, angle * 0.6, -angle * 0.8, 0.0;
    const Eigen::Isometry3d T = ExpSE3(xi);
    EXPECT_TRUE((LogSE3(T) - xi).isZero(1e-9)) << angle;
    EXPECT_NEAR(Eigen::AngleAxisd(T.linear()).angle(), angle, 1e-9);
  }
}

TEST(Se3Test, InterpolationFollowsAScrewMotion) {
  // A screw: rotation about z with advance along z. Halfway is half the angle
  // and half the advance.
  Eigen::Isometry3d B = Eigen::Isometry3d::Identity();
  B.linear() = Eigen::AngleAxisd(1.0, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  B.translation() = Eigen::Vector3d(0, 0, 0.4);
  const Eigen::Isometry3d half = InterpolateSE3(Eigen::Isometry3d::Identity(), B, 0.5);
  EXPECT_NEAR(Eigen::AngleAxisd(half.linear()).angle(), 0.5, 1e-12);
  EXPECT_NEAR(half.translation().z(), 0.2, 1e-12);
  EXPECT_TRUE(InterpolateSE3(Eigen::Isometry3d::Identity(), B, 1.0).isApprox(B, 1e-12));
}

std::vector<StampedPose> Line(int n) {
  std::vector<StampedPose> out;
  for (int k = 0; k < n; ++k) {
    StampedPose p;
    p.t = 0.1 * k;
    p.world_from_cam.translation() = Eigen::Vector3d(0.01 * k, 0, 0);
    out.push_back(p);
  }
  return out;
}

TEST(AnchorTest, KeyframesEndAtTheirCorrectedPosesAndFramesBetweenBlend) {
  const std::vector<StampedPose> trajectory = Line(11);
  Eigen::Isometry3d shifted = trajectory[10].world_from_cam;
  shifted.translation() += Eigen::Vector3d(0, 0.05, 0);
  const std::vector<StampedPose> out = AnchorToKeyframes(
      trajectory,
      {{0, trajectory[0].world_from_cam, trajectory[0].world_from_cam}, {10, trajectory[10].world_from_cam, shifted}});
  EXPECT_TRUE(out[0].world_from_cam.isApprox(trajectory[0].world_from_cam, 1e-12));
  EXPECT_TRUE(out[10].world_from_cam.isApprox(shifted, 1e-12));
  // A pure translation correction blends linearly: no step at either keyframe.
  for (int k = 0; k <= 10; ++k) EXPECT_NEAR(out[k].world_from_cam.translation().y(), 0.005 * k, 1e-12) << k;
}

TEST(AnchorTest, FramesOutsideTheKeyframesTakeTheNearestCorrection) {
  const std::vector<StampedPose> trajectory = Line(8);
  Eigen::Isometry3d c = Eigen::Isometry3d::Identity();
  c.translation() = Eigen::Vector3d(0, 0, 0.1);
  const std::vector<StampedPose> out =
      AnchorToKeyframes(trajectory, {{2, trajectory[2].world_from_cam, c * trajectory[2].world_from_cam},
                                     {5, trajectory[5].world_from_cam, c * trajectory[5].world_from_cam}});
  for (int k : {0, 1, 6, 7}) EXPECT_NEAR(out[k].world_from_cam.translation().z(), 0.1, 1e-12) << k;
  EXPECT_TRUE(AnchorToKeyframes(trajectory, {})[3].world_from_cam.isApprox(trajectory[3].world_from_cam));
}

}  // namespace
}  // namespace recon
