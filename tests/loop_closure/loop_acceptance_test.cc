// Loop acceptance (issue 19, part 4): the single-candidate rules on verification edges, and the
// consistency tests (a loop against the odometry, two loops against each other: PCM, Mangelson et
// al. 2018) on synthetic trajectories whose noise is drawn from the very covariances the tests use.
#include "stages/loop_closure/loop_acceptance.h"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <random>
#include <string>
#include <vector>

#include "pipeline/core/depth_noise.h"
#include "pipeline/core/rigid.h"
#include "stages/loop_closure/loop_consistency.h"
#include "stages/optimisation/optimisation_stage.h"

namespace recon {
namespace {

using Vector6 = Eigen::Matrix<double, 6, 1>;

// T * Exp(d) to first order, d = (rho, phi): the perturbation convention of edge.h.
Eigen::Isometry3d Perturbed(const Eigen::Isometry3d& T, const Vector6& d) {
  Eigen::Isometry3d E = Eigen::Isometry3d::Identity();
  const double angle = d.tail<3>().norm();
  if (angle > 0) E.linear() = Eigen::AngleAxisd(angle, d.tail<3>() / angle).toRotationMatrix();
  E.translation() = d.head<3>();
  return T * E;
}

Eigen::Isometry3d Pose(double tx, double ty, double tz, double yaw_deg) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(yaw_deg * M_PI / 180, Eigen::Vector3d(0.2, 1, 0.1).normalized()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(tx, ty, tz);
  return T;
}

// ---- Single-candidate rules ----

PairEstimate Estimate(const std::string& method, bool ok, int inliers, double quality, double rmse,
                      const Eigen::Isometry3d& T = Eigen::Isometry3d::Identity()) {
  PairEstimate e;
  e.method = method;
  e.ok = ok;
  e.inliers = inliers;
  e.quality = ok ? std::optional<double>(quality) : std::nullopt;
  e.rmse = rmse;
  e.T_i_j = T;
  if (!ok) e.reason = method + " failed";
  return e;
}

Edge Combined(Combination how, const PairEstimate& e2, const PairEstimate& e3) {
  Edge e;
  e.method = "combined";
  e.ok = e2.ok || e3.ok;
  e.reason = e.ok ? "" : "2d: failed; 3d: failed";
  e.combination = how;
  e.estimate_2d = e2;
  e.estimate_3d = e3;
  return e;
}

double NotCalled() {
  ADD_FAILURE() << "the expected RMSE is only needed for a 3D-only candidate";
  return 1;
}

TEST(LoopAcceptanceTest, AgreeingEstimatesAreAcceptedAndDisagreeingOnesRejectedWithTheirDifference) {
  const LoopAcceptanceOptions o;
  const Edge agree =
      Combined(Combination::kAgree, Estimate("2d", true, 45, 0.3, 0.01), Estimate("3d", true, 900, 0.52, 0.012));
  const LoopVerdict a = JudgeVerification(agree, o, NotCalled);
  EXPECT_TRUE(a.accepted);
  EXPECT_EQ(a.rule, kRuleAgree);

  const Edge disagree = Combined(Combination::kDisagree, Estimate("2d", true, 300, 0.9, 0.01, Pose(0.31, 0, 0, 0)),
                                 Estimate("3d", true, 4000, 0.95, 0.008, Pose(0, 0, 0, 12)));
  const LoopVerdict d = JudgeVerification(disagree, o, NotCalled);
  EXPECT_FALSE(d.accepted);
  EXPECT_EQ(d.kind, kRejectDisagree);
  EXPECT_NE(d.reason.find("2d and 3d disagree: 0.31 m / 12.0 deg"), std::string::npos) << d.reason;
}

TEST(LoopAcceptanceTest, ASingle2dEstimateNeedsManyInliersAndAHighRatio) {
  LoopAcceptanceOptions o;
  o.strict_2d_min_inliers = 80;
  const auto judge = [&](int inliers, double ratio) {
    return JudgeVerification(
        Combined(Combination::kOnly2d, Estimate("2d", true, inliers, ratio, 0.01), Estimate("3d", false, 0, 0, 0)), o,
        NotCalled);
  };
  const LoopVerdict few = judge(52, 0.9);
  EXPECT_FALSE(few.accepted);
  EXPECT_EQ(few.kind, kRejectStrict2d);
  EXPECT_NE(few.reason.find("52 inliers < 80"), std::string::npos) << few.reason;
  const LoopVerdict low_ratio = judge(200, 0.35);
  EXPECT_FALSE(low_ratio.accepted);
  EXPECT_NE(low_ratio.reason.find("inlier ratio 0.35 < 0.60"), std::string::npos) << low_ratio.reason;
  const LoopVerdict good = judge(120, 0.8);
  EXPECT_TRUE(good.accepted);
  EXPECT_EQ(good.rule, kRuleStrict2d);
  // A plain 2D verification (no clouds) is a single estimate too.
  Edge plain;
  plain.method = "2d";
  plain.ok = true;
  plain.inliers = 50;
  plain.quality = 0.9;
  EXPECT_EQ(JudgeVerification(plain, o, NotCalled).kind, kRejectStrict2d);
}

TEST(LoopAcceptanceTest, ASingle3dEstimateNeedsAHighFitnessAndTheRmseTheNoiseModelExpects) {
  const LoopAcceptanceOptions o;
  const double expected = ExpectedAlignedRmse(0.02, KinectDepthSigma(1.5), KinectDepthSigma(1.5));
  int calls = 0;
  const auto judge = [&](double fitness, double rmse) {
    return JudgeVerification(
        Combined(Combination::kOnly3d, Estimate("2d", false, 0, 0, 0), Estimate("3d", true, 3000, fitness, rmse)), o,
        [&] {
          ++calls;
          return expected;
        });
  };
  const LoopVerdict low = judge(0.6, 0.5 * expected);
  EXPECT_FALSE(low.accepted);
  EXPECT_EQ(low.kind, kRejectStrict3d);
  EXPECT_NE(low.reason.find("fitness 0.600 < 0.700"), std::string::npos) << low.reason;
  const LoopVerdict rough = judge(0.9, 2 * expected);
  EXPECT_FALSE(rough.accepted);
  EXPECT_NE(rough.reason.find("rmse"), std::string::npos) << rough.reason;
  const LoopVerdict good = judge(0.9, expected);
  EXPECT_TRUE(good.accepted);
  EXPECT_EQ(good.rule, kRuleStrict3d);
  EXPECT_EQ(calls, 3);
}

TEST(LoopAcceptanceTest, AFailedVerificationIsRejectedWithItsReason) {
  Edge failed = Combined(Combination::kBothFailed, Estimate("2d", false, 0, 0, 0), Estimate("3d", false, 0, 0, 0));
  const LoopVerdict v = JudgeVerification(failed, LoopAcceptanceOptions(), NotCalled);
  EXPECT_FALSE(v.accepted);
  EXPECT_EQ(v.kind, kRejectVerification);
  EXPECT_NE(v.reason.find("2d: failed; 3d: failed"), std::string::npos) << v.reason;
}

TEST(LoopAcceptanceTest, TheExpectedRmseIsTheLatticeOffsetAndBothPointsNoise) {
  EXPECT_NEAR(ExpectedAlignedRmse(0.02, 0, 0), 0.02 / std::sqrt(6.0), 1e-12);
  EXPECT_NEAR(ExpectedAlignedRmse(0, 0.003, 0.004), 0.005, 1e-12);
  // Monte Carlo of the lattice part: a point uniform in a square cell, distance to the nearest corner.
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-0.5, 0.5);
  double sum = 0;
  const int n = 200000;
  for (int k = 0; k < n; ++k) {
    const double x = u(rng), y = u(rng);
    sum += x * x + y * y;
  }
  EXPECT_NEAR(std::sqrt(sum / n), 1 / std::sqrt(6.0), 2e-3);
  const std::vector<Eigen::Vector3f> near = {{0, 0, 0.8f}}, far = {{0, 0, 1.8f}};
  EXPECT_LT(DepthSigmaRms(near, DepthNoise{}), DepthSigmaRms(far, DepthNoise{}));
}

// ---- Consistency ----

struct Chain {
  std::vector<Eigen::Isometry3d> truth, estimate;  // world_from_cam per index
  std::vector<Information6> info;                  // per step (index 0 unused)
  std::vector<Covariance6> cov;
};

Covariance6 RandomCovariance(std::mt19937& rng, double sigma_t, double sigma_r) {
  std::normal_distribution<double> g(0, 1);
  Covariance6 A;
  for (int r = 0; r < 6; ++r)
    for (int c = 0; c < 6; ++c) A(r, c) = 0.3 * g(rng);
  A.diagonal() += Vector6::Ones();
  Vector6 s;
  s << sigma_t, sigma_t, sigma_t, sigma_r, sigma_r, sigma_r;
  const Covariance6 C = s.asDiagonal() * (A * A.transpose()) * s.asDiagonal();
  return 0.5 * (C + C.transpose());
}

Vector6 Sample(std::mt19937& rng, const Covariance6& C) {
  std::normal_distribution<double> g(0, 1);
  Vector6 z;
  for (int k = 0; k < 6; ++k) z(k) = g(rng);
  return Eigen::LLT<Covariance6>(C).matrixL() * z;
}

// A winding trajectory of n poses, with per-step covariances; `estimate` re-drawn by Redraw.
Chain MakeChain(size_t n, std::mt19937& rng) {
  Chain c;
  c.truth.push_back(Eigen::Isometry3d::Identity());
  c.info.push_back(Information6::Zero());
  c.cov.push_back(Covariance6::Zero());
  for (size_t k = 1; k < n; ++k) {
    c.truth.push_back(c.truth.back() * Pose(0.08, 0.01, 0.02, 6.0));
    c.cov.push_back(RandomCovariance(rng, 0.004, 0.003));
    c.info.push_back(c.cov.back().inverse());
  }
  c.estimate = c.truth;
  return c;
}

void Redraw(std::mt19937& rng, Chain* c) {
  for (size_t k = 1; k < c->truth.size(); ++k)
    c->estimate[k] = c->estimate[k - 1] * Perturbed(c->truth[k - 1].inverse() * c->truth[k], Sample(rng, c->cov[k]));
}

LoopMeasurement TrueLoop(const Chain& c, size_t a, size_t b) {
  return {a, b, c.truth[a].inverse() * c.truth[b], Information6::Zero()};
}

TEST(LoopConsistencyTest, ChiSquareQuantilesOfSixDegreesOfFreedom) {
  EXPECT_NEAR(ChiSquare6Quantile(0.5), 5.3481, 1e-3);
  EXPECT_NEAR(ChiSquare6Quantile(0.999), 22.4577, 1e-3);
  EXPECT_NEAR(ChiSquare6Quantile(0.9), 10.6446, 1e-3);
  EXPECT_THROW(ChiSquare6Quantile(1.0), std::invalid_argument);
}

TEST(LoopConsistencyTest, TheOdometrysRelativeCovarianceIsTheOptimisersComposition) {
  std::mt19937 rng(1);
  const Chain c = MakeChain(40, rng);
  const OdometryCovariance odo(c.truth, c.info);
  for (const auto& [a, b] : std::vector<std::pair<size_t, size_t>>{{0, 39}, {5, 17}, {12, 13}, {20, 38}}) {
    std::vector<Eigen::Isometry3d> steps;
    std::vector<Information6> infos;
    for (size_t k = a + 1; k <= b; ++k) {
      steps.push_back(c.truth[k - 1].inverse() * c.truth[k]);
      infos.push_back(c.info[k]);
    }
    const Covariance6 composed = ComposeInformation(steps, infos).inverse();
    const Covariance6 ours = odo.RelativeCovariance(a, b);
    EXPECT_LT((ours - composed).norm(), 1e-6 * composed.norm()) << a << "-" << b;
  }
}

// The squared Mahalanobis distances of right loops under noise drawn from the stated covariances
// are chi-square(6): mean 6, 90 % below the 0.9 quantile. Loop pairs with disjoint, nested, shared
// and overlapping odometry stretches.
TEST(LoopConsistencyTest, RightLoopsUnderTheirOwnNoiseAreChiSquareDistributed) {
  std::mt19937 rng(7);
  Chain c = MakeChain(60, rng);
  struct Case {
    size_t a, b, c, d;
  };
  const std::vector<Case> cases = {{2, 20, 30, 55}, {5, 40, 20, 55}, {0, 50, 10, 30}, {3, 45, 3, 52}, {10, 58, 25, 58}};
  const int samples = 1500;
  const double q90 = ChiSquare6Quantile(0.9);
  // Loops a little less and much less precise than the odometry between them.
  for (const Covariance6& loop_cov : {RandomCovariance(rng, 0.01, 0.005), RandomCovariance(rng, 0.05, 0.04)})
    for (const Case& k : cases) {
      double sum = 0, sum_unary = 0;
      int below = 0;
      for (int s = 0; s < samples; ++s) {
        Redraw(rng, &c);
        LoopMeasurement x = TrueLoop(c, k.a, k.b), y = TrueLoop(c, k.c, k.d);
        x.T_a_b = Perturbed(x.T_a_b, Sample(rng, loop_cov));
        y.T_a_b = Perturbed(y.T_a_b, Sample(rng, loop_cov));
        x.information = y.information = loop_cov.inverse();
        const OdometryCovariance odo(c.estimate, c.info);
        const double d2 = CheckCycle(x, y, odo).mahalanobis2;
        sum += d2;
        below += d2 <= q90;
        sum_unary += CheckAgainstOdometry(x, odo).mahalanobis2;
      }
      EXPECT_NEAR(sum / samples, 6.0, 0.5) << k.a << "-" << k.b << " / " << k.c << "-" << k.d;
      EXPECT_NEAR(static_cast<double>(below) / samples, 0.9, 0.03) << k.a << "-" << k.b << " / " << k.c << "-" << k.d;
      EXPECT_NEAR(sum_unary / samples, 6.0, 0.5) << k.a << "-" << k.b;
    }
}

// A wrong loop that the odometry alone cannot tell (its error is within the long stretch's
// covariance) contradicts a right loop nearby.
TEST(LoopConsistencyTest, AWrongLoopWithinTheOdometrysUncertaintyContradictsARightOneNearby) {
  std::mt19937 rng(11);
  Chain c = MakeChain(60, rng);
  for (size_t k = 1; k < c.cov.size(); ++k) {  // a loose odometry: 3 cm and 2 degrees per step
    c.cov[k] = RandomCovariance(rng, 0.03, 0.035);
    c.info[k] = c.cov[k].inverse();
  }
  Redraw(rng, &c);
  const Covariance6 loop_cov = RandomCovariance(rng, 0.005, 0.003);
  LoopMeasurement right = TrueLoop(c, 1, 57), wrong = TrueLoop(c, 2, 58);
  right.information = wrong.information = loop_cov.inverse();
  wrong.T_a_b = wrong.T_a_b * Pose(0.25, 0, 0, 8);
  const OdometryCovariance odo(c.estimate, c.info);
  const double bound = ChiSquare6Quantile(0.999);
  EXPECT_LE(CheckAgainstOdometry(wrong, odo).mahalanobis2, bound) << "the odometry alone should not tell";
  EXPECT_GT(CheckCycle(right, wrong, odo).mahalanobis2, bound);
  EXPECT_GT(CheckCycle(wrong, right, odo).mahalanobis2, bound) << "the test is symmetric in its loops";
}

TEST(LoopConsistencyTest, TheLargestConsistentSetIsAMaximumCliqueWithDeterministicTies) {
  const auto graph = [](size_t n, const std::vector<std::pair<size_t, size_t>>& edges) {
    std::vector<std::vector<char>> g(n, std::vector<char>(n, 0));
    for (const auto& [a, b] : edges) g[a][b] = g[b][a] = 1;
    return g;
  };
  const std::vector<std::vector<double>> zero(7, std::vector<double>(7, 0.0));
  // {0, 2, 4, 6} and {1, 3, 5}, with a few edges between them.
  const auto g = graph(7, {{0, 2}, {0, 4}, {0, 6}, {2, 4}, {2, 6}, {4, 6}, {1, 3}, {1, 5}, {3, 5}, {1, 2}, {3, 4}});
  EXPECT_EQ(LargestConsistentSet(g, zero), (std::vector<size_t>{0, 2, 4, 6}));
  // Two triangles: the smaller total cost wins; with equal costs, the one listed first.
  const auto t = graph(6, {{0, 1}, {0, 2}, {1, 2}, {3, 4}, {3, 5}, {4, 5}});
  std::vector<std::vector<double>> cost(6, std::vector<double>(6, 1.0));
  EXPECT_EQ(LargestConsistentSet(t, cost), (std::vector<size_t>{0, 1, 2}));
  cost[0][1] = cost[1][0] = 5.0;
  EXPECT_EQ(LargestConsistentSet(t, cost), (std::vector<size_t>{3, 4, 5}));
  EXPECT_EQ(LargestConsistentSet(graph(1, {}), {{0.0}}), (std::vector<size_t>{0}));
  EXPECT_TRUE(LargestConsistentSet({}, {}).empty());
}

}  // namespace
}  // namespace recon
