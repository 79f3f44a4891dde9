// FitRigidPlacement: one transform placing a chain among fixed poses from relative measurements.
#include "stages/optimisation/rigid_placement.h"

#include <gtest/gtest.h>

#include <random>

namespace recon {
namespace {

Eigen::Isometry3d Pose(const Eigen::Vector3d& p, const Eigen::Vector3d& axis_angle) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  if (axis_angle.norm() > 0) T.linear() = Eigen::AngleAxisd(axis_angle.norm(), axis_angle.normalized()).toRotationMatrix();
  T.translation() = p;
  return T;
}

// Measurements made from a known transform are fitted back to it from a start 0.3 m / 20 degrees off,
// and one wrong measurement among them is held off by the Huber loss.
TEST(FitRigidPlacement, RecoversTheTransformAndResistsOneWrongMeasurement) {
  const Eigen::Isometry3d truth = Pose({1.0, -0.5, 0.2}, {0.1, 0.3, -0.8});
  std::mt19937 rng(5);
  std::normal_distribution<double> n(0, 0.002);
  std::vector<RigidPlacementTerm> terms;
  for (int k = 0; k < 12; ++k) {
    RigidPlacementTerm t;
    t.world_from_i = Pose({0.2 * k, 0.1, 0}, {0, 0.05 * k, 0});
    t.chain_from_j = Pose({0.1 * k, 0, 0.05 * k}, {0.02 * k, 0, 0.03});
    const Eigen::Isometry3d noise = Pose({n(rng), n(rng), n(rng)}, {n(rng), n(rng), n(rng)});
    t.T_i_j = t.world_from_i.inverse() * truth * t.chain_from_j * noise;
    t.information = Information6::Identity() * (1.0 / (0.002 * 0.002));
    terms.push_back(t);
  }
  terms[3].T_i_j = terms[3].T_i_j * Pose({0.2, 0, 0}, {0, 0, 0.2});  // wrong by 0.2 m / 11 degrees
  const Eigen::Isometry3d start = truth * Pose({0.3, 0, 0}, {0, 0.35, 0});
  const RigidPlacementResult r = FitRigidPlacement(terms, start, 3.0);
  ASSERT_TRUE(r.ok) << r.message;
  const Eigen::Isometry3d d = truth.inverse() * r.world_from_chain;
  EXPECT_LT(d.translation().norm(), 0.004) << r.message;
  EXPECT_LT(Eigen::AngleAxisd(d.linear()).angle(), 0.004);
  ASSERT_EQ(r.chi.size(), terms.size());
  EXPECT_GT(r.chi[3], 10.0);  // the wrong one stands out
  EXPECT_LT(r.chi[0], 10.0);
}

TEST(FitRigidPlacement, NoMeasurementIsNotASolution) {
  const RigidPlacementResult r = FitRigidPlacement({}, Eigen::Isometry3d::Identity(), 3.0);
  EXPECT_FALSE(r.ok);
}

}  // namespace
}  // namespace recon
