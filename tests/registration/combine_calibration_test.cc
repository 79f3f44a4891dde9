// The session calibration of the 2D covariance against the 3D one (register_3d.h,
// Calibrate2dVariance / RefuseCombined), on simulated pairs with known noise.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "stages/registration/register_3d.h"

namespace recon {
namespace {

using Vector6d = Eigen::Matrix<double, 6, 1>;

Eigen::Isometry3d Exp(const Vector6d& v) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  if (v.tail<3>().norm() > 0) T.linear() = Eigen::AngleAxisd(v.tail<3>().norm(), v.tail<3>().normalized()).toRotationMatrix();
  T.translation() = v.head<3>();
  return T;
}

Information6 Diagonal(double sigma_t, double sigma_r) {
  Information6 info = Information6::Zero();
  info.diagonal() << Eigen::Vector3d::Constant(1 / (sigma_t * sigma_t)), Eigen::Vector3d::Constant(1 / (sigma_r * sigma_r));
  return info;
}

// Pairs whose 2D estimate has `true_2d` times the sigma its information claims and whose 3D estimate
// has exactly the claimed sigma (plus a constant 3D offset `bias`).
std::vector<AgreeingPair> Simulate(double true_2d, int n, const Vector6d& bias = Vector6d::Zero(), unsigned seed = 3) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> g(0, 1);
  const double st2 = 0.0005, sr2 = 0.0004, st3 = 0.004, sr3 = 0.004;  // claimed sigmas, m and rad
  std::vector<AgreeingPair> pairs;
  for (int k = 0; k < n; ++k) {
    Vector6d truth, e2, e3;
    for (int a = 0; a < 6; ++a) {
      truth(a) = 0.01 * g(rng);
      e2(a) = true_2d * (a < 3 ? st2 : sr2) * g(rng);
      e3(a) = (a < 3 ? st3 : sr3) * g(rng);
    }
    AgreeingPair p;
    p.T2d = Exp(truth) * Exp(e2);
    p.T3d = Exp(truth) * Exp(e3 + bias);
    p.info2d = Diagonal(st2, sr2);
    p.info3d = Diagonal(st3, sr3);
    pairs.push_back(p);
  }
  return pairs;
}

TEST(Calibrate2dVariance, RecoversHowMuchTheTwoDCovarianceUnderstates) {
  for (const double true_2d : {6.0, 10.0}) {
    const Calibration2d c = Calibrate2dVariance(Simulate(true_2d, 400), 1.0, 20);
    // The variance factor is the square of the sigma ratio; the median statistic over 400 pairs
    // pins it to ~15%. (A 2D error well below the 3D one, e.g. 3x its claim here, moves the median
    // by less than its noise and is not detected: see ConsistentCovariancesKeepFactorOne.)
    EXPECT_NEAR(c.factor, true_2d * true_2d, 0.15 * true_2d * true_2d) << c.reason;
    EXPECT_LT(c.bias_t2, 22.5);
    EXPECT_EQ(c.pairs, 400u);
  }
}

TEST(Calibrate2dVariance, ConsistentCovariancesKeepFactorOne) {
  const Calibration2d c = Calibrate2dVariance(Simulate(1.0, 400), 1.0, 20);
  EXPECT_EQ(c.factor, 1.0);
  EXPECT_NE(c.reason.find("within the claimed covariances"), std::string::npos) << c.reason;
}

TEST(Calibrate2dVariance, BiasedPathOrTooFewPairsKeepFactorOne) {
  Vector6d bias = Vector6d::Zero();
  bias(4) = 0.002;  // 0.11 degrees about y in every pair: ICP's bias on far Kinect depth
  const Calibration2d biased = Calibrate2dVariance(Simulate(6.0, 200, bias), 1.0, 20);
  EXPECT_EQ(biased.factor, 1.0);
  EXPECT_GT(biased.bias_t2, 22.5);
  EXPECT_NE(biased.reason.find("systematically"), std::string::npos) << biased.reason;

  const Calibration2d few = Calibrate2dVariance(Simulate(6.0, 10), 1.0, 20);
  EXPECT_EQ(few.factor, 1.0);
  EXPECT_TRUE(few.too_few);
  EXPECT_FALSE(biased.too_few);
  EXPECT_NE(few.reason.find("fewer than"), std::string::npos) << few.reason;
}

TEST(Calibrate2dVariance, ThreeDFactorScalesTheThreeDCovariance) {
  // With 3D claimed 2x too large in sigma (factor 0.25 in variance), the 2D factor is only
  // recovered when the 3D covariance is scaled back.
  std::vector<AgreeingPair> pairs = Simulate(6.0, 400);
  for (AgreeingPair& p : pairs) p.info3d /= 4;  // claims sigma 2x its true noise
  EXPECT_NEAR(Calibrate2dVariance(pairs, 0.25, 20).factor, 36, 0.15 * 36);
  EXPECT_LT(Calibrate2dVariance(pairs, 1.0, 20).factor, 36 * 0.5);
}

TEST(RefuseCombined, FusesAgreeingPairsWithTheFactorsAndLeavesOthersAlone) {
  const std::vector<AgreeingPair> pairs = Simulate(1.0, 1);
  Edge e2d, e3d;
  e2d.ok = e3d.ok = true;
  e2d.T_i_j = pairs[0].T2d;
  e2d.information = pairs[0].info2d;
  e3d.T_i_j = pairs[0].T3d;
  e3d.information = pairs[0].info3d;
  Edge combined = FuseEstimates(e2d, e3d);
  combined.method = "combined";
  combined.combination = Combination::kAgree;
  combined.combination_note = "2d and 3d agree (0.001 m, 0.10 deg): 3d refined from the 2d guess";
  combined.estimate_2d = EstimateOf(e2d);
  combined.estimate_3d = EstimateOf(e3d);
  const auto distance = [](const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
    return (a.inverse() * b).translation().norm();
  };
  // Factor 1 reproduces the plain fusion.
  Edge same = combined;
  RefuseCombined(1.0, 1.0, &same);
  EXPECT_LT(distance(same.T_i_j, combined.T_i_j), 1e-12);
  // A huge 2D factor moves the estimate onto the 3D one, and the information drops to the 3D one's.
  Edge towards_3d = combined;
  RefuseCombined(1e8, 1.0, &towards_3d);
  EXPECT_LT(distance(towards_3d.T_i_j, e3d.T_i_j), 1e-6);
  EXPECT_NEAR(towards_3d.information(0, 0), e3d.information(0, 0), 1e-3 * e3d.information(0, 0));
  EXPECT_DOUBLE_EQ(towards_3d.diagnostics["variance_factors"]["2d"].get<double>(), 1e8);
  // A pair that did not agree is left as it was.
  Edge chose = combined;
  chose.combination = Combination::kDisagree;
  chose.combination_note = "2d and 3d disagree (0.100 m, 4.00 deg): chose 3d";
  const Eigen::Isometry3d before = chose.T_i_j;
  RefuseCombined(1e8, 1.0, &chose);
  EXPECT_EQ(before.matrix(), chose.T_i_j.matrix());
  EXPECT_FALSE(chose.diagnostics.contains("variance_factors"));

  // Unchecked 2D information (too few agreeing pairs): the 3D estimate and information alone.
  Edge alone = combined;
  UseThreeDOfAgreement(&alone);
  EXPECT_EQ(alone.T_i_j.matrix(), e3d.T_i_j.matrix());
  EXPECT_TRUE(alone.information.isApprox(e3d.information));
  EXPECT_GT(distance(combined.T_i_j, e3d.T_i_j), 1e-6) << "the fusion had moved off the 3D estimate";
  EXPECT_TRUE(alone.diagnostics.contains("fusion"));
  Edge chose_alone = chose;
  UseThreeDOfAgreement(&chose_alone);
  EXPECT_EQ(before.matrix(), chose_alone.T_i_j.matrix());
}

}  // namespace
}  // namespace recon
