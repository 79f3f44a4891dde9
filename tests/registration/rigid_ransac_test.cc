// Tests of the robust rigid fit on synthetic correspondences with a known motion: a room-like
// volume seen from two poses, Kinect-like depth noise (DepthSigma), pixel noise, random outliers.
#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "stages/registration/rigid_ransac.h"
#include "pipeline/core/depth_noise.h"

namespace recon {
namespace {

constexpr double kPi = 3.14159265358979323846;

Eigen::Isometry3d KnownMotion() {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(8.0 * kPi / 180, Eigen::Vector3d(0.3, 1, 0.2).normalized()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(0.15, -0.05, 0.2);
  return T;
}

double RotationErrorDeg(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return Eigen::AngleAxisd(a.transpose() * b).angle() * 180 / kPi;
}

// How points are perturbed: along the viewing ray with DepthSigma plus +-0.5 px on the pixel (what a
// depth camera does), or isotropically with DepthSigma per axis (the model the information assumes).
enum class Noise { kNone, kDepthAndPixel, kIsotropic };

struct Scene {
  std::vector<Correspondence> c;
  std::vector<bool> is_inlier;  // ground truth
  Eigen::Isometry3d T_i_j;
};

class SceneMaker {
 public:
  SceneMaker(uint64_t seed, const Intrinsics& K) : rng_(seed), K_(K) {}

  // A true scene point in frame j: pixel uniform over the image, depth uniform in [near, far].
  Eigen::Vector3d RandomPoint(double near, double far) {
    return K_.Backproject(Uniform(0, K_.width), Uniform(0, K_.height), Uniform(near, far));
  }

  // What the sensor reports for true point x (camera frame): p and its pixel.
  void Observe(const Eigen::Vector3d& x, Noise noise, Eigen::Vector3d* p, Eigen::Vector2d* uv) {
    *uv = K_.Project(x);
    *p = x;
    if (noise == Noise::kDepthAndPixel) {
      *uv += Eigen::Vector2d(Uniform(-0.5, 0.5), Uniform(-0.5, 0.5));
      *p = K_.Backproject(uv->x(), uv->y(), x.z() + KinectDepthSigma(x.z()) * normal_(rng_));
    } else if (noise == Noise::kIsotropic) {
      *p += KinectDepthSigma(x.z()) * Eigen::Vector3d(normal_(rng_), normal_(rng_), normal_(rng_));
      *uv = K_.Project(*p);
    }
  }

  // n correspondences, a fraction of them outliers (a real point of frame j matched to an unrelated
  // real point of frame i), depths in [near, far] and every point inside both images.
  Scene Make(int n, double outlier_fraction, Noise noise, const Eigen::Isometry3d& T_i_j, double near = 0.5,
             double far = 4.0) {
    Scene s;
    s.T_i_j = T_i_j;
    const int outliers = static_cast<int>(std::lround(n * outlier_fraction));
    while (static_cast<int>(s.c.size()) < n) {
      const Eigen::Vector3d xj = RandomPoint(near, far);
      const Eigen::Vector3d xi = T_i_j * xj;
      const Eigen::Vector2d uvi = K_.Project(xi);
      if (xi.z() < near || uvi.x() < 0 || uvi.x() > K_.width || uvi.y() < 0 || uvi.y() > K_.height) continue;
      const bool outlier = static_cast<int>(s.c.size()) < outliers;
      Correspondence c;
      Observe(xj, noise, &c.p_j, &c.uv_j);
      Observe(outlier ? RandomPoint(near, far) : xi, noise, &c.p_i, &c.uv_i);
      s.c.push_back(c);
      s.is_inlier.push_back(!outlier);
    }
    // Outliers spread through the list, as matching would give them.
    std::vector<int> order(n);
    for (int k = 0; k < n; ++k) order[k] = k;
    std::shuffle(order.begin(), order.end(), rng_);
    Scene shuffled = s;
    for (int k = 0; k < n; ++k) {
      shuffled.c[k] = s.c[order[k]];
      shuffled.is_inlier[k] = s.is_inlier[order[k]];
    }
    return shuffled;
  }

 private:
  double Uniform(double a, double b) { return std::uniform_real_distribution<double>(a, b)(rng_); }

  std::mt19937_64 rng_;
  Intrinsics K_;
  std::normal_distribution<double> normal_;
};

// Misclassified correspondences of a fit against the scene's ground truth.
struct Classification {
  int missed = 0;           // true inliers not among the fit's inliers
  int false_inliers = 0;    // outliers among them
};

Classification Classify(const Scene& s, const RigidFit& fit) {
  std::vector<bool> in(s.c.size(), false);
  for (int k : fit.inliers) in[k] = true;
  Classification c;
  for (size_t k = 0; k < s.c.size(); ++k) {
    if (s.is_inlier[k] && !in[k]) ++c.missed;
    if (!s.is_inlier[k] && in[k]) ++c.false_inliers;
  }
  return c;
}

TEST(RigidRansac, RecoversKnownMotionWithSeventyPercentOutliers) {
  const Intrinsics K;
  double worst_t = 0, worst_r = 0;
  for (uint64_t trial = 0; trial < 5; ++trial) {
    SceneMaker maker(100 + trial, K);
    const Scene s = maker.Make(500, 0.7, Noise::kDepthAndPixel, KnownMotion());
    const RigidFit fit = EstimateRigidRansac(s.c, K, RansacOptions(), 7 + trial);
    ASSERT_TRUE(fit.ok) << fit.reason;
    const double dt = (fit.T_i_j.translation() - s.T_i_j.translation()).norm();
    const double dr = RotationErrorDeg(fit.T_i_j.linear(), s.T_i_j.linear());
    EXPECT_LT(dt, 0.01) << "trial " << trial;
    EXPECT_LT(dr, 0.5) << "trial " << trial;
    worst_t = std::max(worst_t, dt);
    worst_r = std::max(worst_r, dr);
    const Classification cls = Classify(s, fit);
    EXPECT_LE(cls.missed, 3) << "of 150 true inliers, trial " << trial;  // only tails near the threshold
    EXPECT_LE(cls.false_inliers, 1) << "trial " << trial;
    EXPECT_TRUE(std::is_sorted(fit.inliers.begin(), fit.inliers.end()));
    EXPECT_GT(fit.rmse, 0);
    EXPECT_LT(fit.rmse, 0.05);
    EXPECT_LE(fit.iterations, RansacOptions().max_iterations);
  }
  std::printf("70%% outliers, 5 scenes: worst translation error %.2f mm, rotation error %.3f deg\n", 1e3 * worst_t,
              worst_r);
}

TEST(RigidRansac, PairwiseDistancesAgreeAcceptsRigidAndRejectsNonRigidTriples) {
  const Eigen::Vector3d a[3] = {{0, 0, 1}, {1, 0, 2}, {0, 1, 3}};
  Eigen::Vector3d b[3];
  for (int k = 0; k < 3; ++k) b[k] = KnownMotion() * a[k];
  EXPECT_TRUE(PairwiseDistancesAgree(a, b, 0.02, 0.03));
  b[2] += Eigen::Vector3d(0.3, 0, 0);  // one point elsewhere: not a rigid image of the triple
  EXPECT_FALSE(PairwiseDistancesAgree(a, b, 0.02, 0.03));
  // The allowed change is tolerance + relative * distance: 1 m may become 1.04 m, not 1.06 m.
  const Eigen::Vector3d c[3] = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  Eigen::Vector3d d[3] = {c[0], {1.04, 0, 0}, c[2]};
  EXPECT_TRUE(PairwiseDistancesAgree(c, d, 0.01, 0.03));
  d[1].x() = 1.06;
  EXPECT_FALSE(PairwiseDistancesAgree(c, d, 0.01, 0.03));
  d[1] = Eigen::Vector3d(std::nan(""), 0, 0);
  EXPECT_FALSE(PairwiseDistancesAgree(c, d, 0.01, 0.03));
}

TEST(RigidRansac, PrecheckRejectsImpureSamples) {
  const Intrinsics K;
  SceneMaker maker(3, K);
  const Scene s = maker.Make(300, 0.5, Noise::kDepthAndPixel, KnownMotion());
  const RigidFit fit = EstimateRigidRansac(s.c, K, RansacOptions(), 11);
  ASSERT_TRUE(fit.ok) << fit.reason;
  EXPECT_GT(fit.rejected_by_precheck, 0);
  EXPECT_LT(fit.rejected_by_precheck, fit.iterations);
}

TEST(RigidRansac, DeterministicForASeedAndStableAcrossSeeds) {
  const Intrinsics K;
  SceneMaker maker(5, K);
  const Scene s = maker.Make(400, 0.6, Noise::kDepthAndPixel, KnownMotion());
  const RigidFit a = EstimateRigidRansac(s.c, K, RansacOptions(), 42);
  const RigidFit b = EstimateRigidRansac(s.c, K, RansacOptions(), 42);
  ASSERT_TRUE(a.ok && b.ok);
  EXPECT_TRUE(a.T_i_j.matrix() == b.T_i_j.matrix());  // bit-identical
  EXPECT_EQ(a.inliers, b.inliers);
  EXPECT_EQ(a.iterations, b.iterations);
  EXPECT_EQ(a.rejected_by_precheck, b.rejected_by_precheck);
  EXPECT_TRUE(a.information == b.information);
  for (uint64_t seed : {1, 2, 3, 1234567}) {
    const RigidFit c = EstimateRigidRansac(s.c, K, RansacOptions(), seed);
    ASSERT_TRUE(c.ok) << c.reason;
    EXPECT_LT((c.T_i_j.translation() - a.T_i_j.translation()).norm(), 0.002) << "seed " << seed;
    EXPECT_LT(RotationErrorDeg(c.T_i_j.linear(), a.T_i_j.linear()), 0.05) << "seed " << seed;
  }
}

TEST(RigidRansac, FailsAsValuesOnUnusableData) {
  const Intrinsics K;
  std::vector<Correspondence> c;
  RigidFit fit;
  EXPECT_NO_THROW(fit = EstimateRigidRansac(c, K, RansacOptions(), 1));
  EXPECT_FALSE(fit.ok);
  EXPECT_EQ(fit.reason, "only 0 correspondences");

  SceneMaker maker(9, K);
  c = maker.Make(2, 0, Noise::kNone, KnownMotion()).c;
  EXPECT_NO_THROW(fit = EstimateRigidRansac(c, K, RansacOptions(), 1));
  EXPECT_FALSE(fit.ok);
  EXPECT_EQ(fit.reason, "only 2 correspondences");

  // Every correspondence wrong.
  const Scene junk = maker.Make(200, 1.0, Noise::kDepthAndPixel, KnownMotion());
  EXPECT_NO_THROW(fit = EstimateRigidRansac(junk.c, K, RansacOptions(), 1));
  EXPECT_FALSE(fit.ok);
  EXPECT_FALSE(fit.reason.empty());

  // All points on one line: no sample fixes a rotation.
  c.clear();
  for (int k = 0; k < 50; ++k) {
    Correspondence x;
    x.p_j = Eigen::Vector3d(0.02 * k, 0, 1.5);
    x.p_i = KnownMotion() * x.p_j;
    x.uv_i = K.Project(x.p_i);
    x.uv_j = K.Project(x.p_j);
    c.push_back(x);
  }
  EXPECT_NO_THROW(fit = EstimateRigidRansac(c, K, RansacOptions(), 1));
  EXPECT_FALSE(fit.ok);
  EXPECT_NE(fit.reason.find("no 3-point sample passed"), std::string::npos) << fit.reason;

  // Correct but too few for min_inliers.
  c = maker.Make(10, 0, Noise::kNone, KnownMotion()).c;
  EXPECT_NO_THROW(fit = EstimateRigidRansac(c, K, RansacOptions(), 1));
  EXPECT_FALSE(fit.ok);
  EXPECT_EQ(fit.reason, "only 10 inliers of 10 correspondences (min_inliers 15)");

  // Non-finite points never break it.
  c = maker.Make(100, 0.2, Noise::kDepthAndPixel, KnownMotion()).c;
  for (int k = 0; k < 100; k += 7) c[k].p_j.z() = std::nan("");
  EXPECT_NO_THROW(fit = EstimateRigidRansac(c, K, RansacOptions(), 1));
  EXPECT_TRUE(fit.ok) << fit.reason;
}

// Right perturbation of edge.h: T Exp(delta) with delta = (rho, phi); first order is all we need.
Eigen::Isometry3d Perturbed(const Eigen::Isometry3d& T, const Eigen::Matrix<double, 6, 1>& d) {
  Eigen::Isometry3d E = Eigen::Isometry3d::Identity();
  const Eigen::Vector3d phi = d.tail<3>();
  if (phi.norm() > 0) E.linear() = Eigen::AngleAxisd(phi.norm(), phi.normalized()).toRotationMatrix();
  E.translation() = d.head<3>();
  return T * E;
}

TEST(RigidRansac, InformationMatchesNumericalJacobianAndIsPositiveDefinite) {
  const Intrinsics K;
  SceneMaker maker(13, K);
  const Scene s = maker.Make(60, 0, Noise::kDepthAndPixel, KnownMotion());
  std::vector<int> all(s.c.size());
  for (size_t k = 0; k < all.size(); ++k) all[k] = static_cast<int>(k);
  const Information6 info = PointToPointInformation(s.c, all, s.T_i_j, DepthNoise{});

  Information6 numeric = Information6::Zero();
  constexpr double h = 1e-6;
  for (const Correspondence& c : s.c) {
    Eigen::Matrix<double, 3, 6> J;
    for (int m = 0; m < 6; ++m) {
      Eigen::Matrix<double, 6, 1> d = Eigen::Matrix<double, 6, 1>::Zero();
      d(m) = h;
      J.col(m) = (Perturbed(s.T_i_j, d) * c.p_j - Perturbed(s.T_i_j, -d) * c.p_j) / (2 * h);
    }
    const double var = std::pow(KinectDepthSigma(c.p_i.z()), 2) + std::pow(KinectDepthSigma(c.p_j.z()), 2);
    numeric += J.transpose() * J / var;
  }
  EXPECT_LT((info - numeric).norm(), 1e-6 * info.norm());
  EXPECT_LT((info - info.transpose()).norm(), 1e-12 * info.norm());
  const Eigen::SelfAdjointEigenSolver<Information6> eig(info);
  EXPECT_GT(eig.eigenvalues().minCoeff(), 0);
}

// The inverse of the information predicts the spread of the estimate: Monte Carlo over noise drawn
// from the model the information assumes (isotropic DepthSigma on both points).
TEST(RigidRansac, InverseInformationPredictsTheEstimateCovariance) {
  const Intrinsics K;
  SceneMaker maker(17, K);
  const Scene truth = maker.Make(120, 0, Noise::kNone, KnownMotion(), 0.5, 3.0);
  std::vector<int> all(truth.c.size());
  for (size_t k = 0; k < all.size(); ++k) all[k] = static_cast<int>(k);
  const Information6 info = PointToPointInformation(truth.c, all, truth.T_i_j, DepthNoise{});
  RansacOptions options;
  options.inlier_reprojection = 50;  // isotropic noise moves pixels more than a depth camera does

  constexpr int kTrials = 400;
  std::vector<Eigen::Matrix<double, 6, 1>> deltas;
  for (int trial = 0; trial < kTrials; ++trial) {
    std::vector<Correspondence> noisy = truth.c;
    for (Correspondence& c : noisy) {
      maker.Observe(Eigen::Vector3d(c.p_i), Noise::kIsotropic, &c.p_i, &c.uv_i);
      maker.Observe(Eigen::Vector3d(c.p_j), Noise::kIsotropic, &c.p_j, &c.uv_j);
    }
    const RigidFit fit = EstimateRigidRansac(noisy, K, options, static_cast<uint64_t>(trial));
    ASSERT_TRUE(fit.ok) << fit.reason;
    // T_est = T_true Exp(delta).
    const Eigen::Isometry3d E = truth.T_i_j.inverse() * fit.T_i_j;
    const Eigen::AngleAxisd aa(E.linear());
    Eigen::Matrix<double, 6, 1> d;
    d << E.translation(), aa.angle() * aa.axis();
    deltas.push_back(d);
  }
  Eigen::Matrix<double, 6, 1> mean = Eigen::Matrix<double, 6, 1>::Zero();
  for (const auto& d : deltas) mean += d / kTrials;
  Information6 cov = Information6::Zero();
  for (const auto& d : deltas) cov += (d - mean) * (d - mean).transpose() / (kTrials - 1);
  // Whitened by the prediction, the empirical covariance should be the identity: all eigenvalues
  // within a factor 2 of 1.
  const Eigen::LLT<Information6> llt(info);
  const Information6 L = llt.matrixL();
  const Information6 whitened = L.transpose() * cov * L;
  const Eigen::SelfAdjointEigenSolver<Information6> eig(whitened);
  EXPECT_GT(eig.eigenvalues().minCoeff(), 0.5) << eig.eigenvalues().transpose();
  EXPECT_LT(eig.eigenvalues().maxCoeff(), 2.0) << eig.eigenvalues().transpose();
  std::printf("whitened covariance eigenvalues (1 = predicted): %.2f .. %.2f\n", eig.eigenvalues().minCoeff(),
              eig.eigenvalues().maxCoeff());
}

// Its speed is measured by BM_Ransac (tests/bench/frontend_bench.cc, scripts/bench), not here: a timed
// unit test fails on a loaded machine or under a sanitizer (this one did, at 7.7 ms under ASan).
TEST(RigidRansac, FiveHundredCorrespondencesWithHalfOutliersFitForEverySeed) {
  const Intrinsics K;
  SceneMaker maker(21, K);
  const Scene s = maker.Make(500, 0.5, Noise::kDepthAndPixel, KnownMotion());
  for (int run = 0; run < 21; ++run) {
    const RigidFit fit = EstimateRigidRansac(s.c, K, RansacOptions(), static_cast<uint64_t>(run));
    ASSERT_TRUE(fit.ok) << "seed " << run;
    EXPECT_GE(fit.inliers.size(), 200u) << "seed " << run;
  }
}

TEST(RigidRansac, OptionsCheckNamesTheField) {
  RansacOptions o;
  EXPECT_NO_THROW(o.Check());
  o.min_inliers = 2;
  try {
    o.Check();
    FAIL() << "min_inliers 2 accepted";
  } catch (const OptionError& e) {
    EXPECT_EQ(e.key(), "min_inliers");
  }
  o = RansacOptions();
  o.confidence = 1.0;
  EXPECT_THROW(o.Check(), OptionError);
  EXPECT_EQ(FieldNames([&](OptionVisitor& v) { o.Describe(v); }).size(), 9u);
}

}  // namespace
}  // namespace recon
