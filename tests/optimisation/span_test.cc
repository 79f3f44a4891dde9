// The odometry edge between two keyframes, composed from the chain: a step-over edge is the measurement
// of the span it covers, so its information must not be given to the frame it skipped.
#include <gtest/gtest.h>

#include <random>

#include "pipeline/core/rigid.h"
#include "stages/optimisation/optimisation_stage.h"

namespace recon {
namespace {

using Vector6d = Eigen::Matrix<double, 6, 1>;

Eigen::Isometry3d RandomStep(std::mt19937* rng) {
  std::normal_distribution<double> n(0, 1);
  Vector6d xi;
  for (int k = 0; k < 6; ++k) xi[k] = (k < 3 ? 0.05 : 0.03) * n(*rng);
  return ExpSE3(xi);
}

Information6 RandomInformation(std::mt19937* rng) {
  std::normal_distribution<double> n(0, 1);
  Eigen::Matrix<double, 6, 6> M;
  for (int r = 0; r < 6; ++r)
    for (int c = 0; c < 6; ++c) M(r, c) = n(*rng);
  return M * M.transpose() * 100 + Information6::Identity() * 50;
}

// Frames 0..4; (2, 3) failed, so the chain holds the step-over (1, 3).
struct Fixture {
  Odometry odo;
  std::vector<Eigen::Isometry3d> T;  // T[k]: the measurement of the chain edge ending at frame k
};

Fixture Make() {
  std::mt19937 rng(7);
  Fixture f;
  const std::vector<std::pair<int, int>> ends = {{0, 1}, {1, 2}, {1, 3}, {3, 4}};
  std::vector<Eigen::Isometry3d> poses(5, Eigen::Isometry3d::Identity());
  for (const auto& [i, j] : ends) {
    Edge e;
    e.i = i;
    e.j = j;
    e.ok = true;
    e.T_i_j = RandomStep(&rng);
    e.information = RandomInformation(&rng);
    poses[j] = poses[i] * e.T_i_j;
    f.odo.chain.push_back(e);
  }
  for (int k = 0; k < 5; ++k) {
    f.odo.frames.push_back(k);
    f.odo.trajectory.push_back({0.1 * k, poses[k]});
  }
  return f;
}

Eigen::Matrix<double, 6, 6> Cov(const Information6& info) { return info.inverse(); }

TEST(ComposeSpansTest, ASpanOverTheSkippedFrameUsesTheStepOverAndNotTheSkippedStep) {
  const Fixture f = Make();
  const std::vector<SpanEdge> spans = ComposeSpans(f.odo, {0, 4});
  ASSERT_EQ(spans.size(), 1u);
  const auto& c = f.odo.chain;
  // The measured path 0 -> 1 -> 3 -> 4; the edge (1, 2) is not on it.
  const Information6 expected =
      ComposeInformation({c[0].T_i_j, c[2].T_i_j, c[3].T_i_j}, {c[0].information, c[2].information, c[3].information});
  EXPECT_TRUE(spans[0].information.isApprox(expected, 1e-9));
  EXPECT_TRUE(spans[0].T_a_b.isApprox(f.odo.trajectory[0].world_from_cam.inverse() * f.odo.trajectory[4].world_from_cam,
                                      1e-12));
  EXPECT_FALSE(spans[0].broken);
}

TEST(ComposeSpansTest, AStepOverAcrossAKeyframeCarriesBothCovariancesToFirstOrder) {
  const Fixture f = Make();
  const std::vector<SpanEdge> spans = ComposeSpans(f.odo, {0, 2, 4});
  ASSERT_EQ(spans.size(), 2u);
  const auto& c = f.odo.chain;
  // Span (2, 4) = T_12^-1 T_13 T_34: its covariance by finite differences over the three measured edges'
  // right perturbations, independent of the adjoint algebra in ComposeSpans.
  const Eigen::Isometry3d T24 = c[1].T_i_j.inverse() * c[2].T_i_j * c[3].T_i_j;
  const auto g = [&](int which, const Vector6d& d) {
    Eigen::Isometry3d A = c[1].T_i_j, B = c[2].T_i_j, C = c[3].T_i_j;
    (which == 0 ? A : which == 1 ? B : C) = (which == 0 ? A : which == 1 ? B : C) * ExpSE3(d);
    return LogSE3(T24.inverse() * A.inverse() * B * C);
  };
  Eigen::Matrix<double, 6, 6> sigma = Eigen::Matrix<double, 6, 6>::Zero();
  const double h = 1e-6;
  for (int which = 0; which < 3; ++which) {
    Eigen::Matrix<double, 6, 6> J;
    for (int k = 0; k < 6; ++k) {
      Vector6d d = Vector6d::Zero();
      d[k] = h;
      J.col(k) = (g(which, d) - g(which, -d)) / (2 * h);
    }
    sigma += J * Cov(c[which + 1].information) * J.transpose();
  }
  const Eigen::Matrix<double, 6, 6> got = Cov(spans[1].information);
  EXPECT_LT((got - sigma).norm(), 1e-6 * sigma.norm()) << "got\n" << got << "\nexpected\n" << sigma;
  // The first span is the plain chain 0 -> 1 -> 2.
  EXPECT_TRUE(spans[0].information.isApprox(
      ComposeInformation({c[0].T_i_j, c[1].T_i_j}, {c[0].information, c[1].information}), 1e-9));
}

TEST(ComposeSpansTest, ABrokenEdgeOnThePathMakesTheSpanBroken) {
  Fixture f = Make();
  f.odo.chain[3].type = "broken";
  const std::vector<SpanEdge> spans = ComposeSpans(f.odo, {0, 2, 4});
  EXPECT_FALSE(spans[0].broken);
  EXPECT_TRUE(spans[1].broken);
}

}  // namespace
}  // namespace recon
