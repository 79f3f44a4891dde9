// RANSAC over 3-point samples (Fischler & Bolles 1981) with the pairwise-distance (rigidity)
// pre-check, Umeyama (1991) minimal fits, a two-sided inlier test (3D distance scaled by the depth
// noise model, and reprojection into frame i), the adaptive sample count of Hartley & Zisserman
// (eq. 4.18), and a refit on all inliers weighted by the depth noise.
#include "stages/registration/rigid_ransac.h"
#include "pipeline/core/depth_noise.h"

#include <fmt/format.h>

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <random>

#include "pipeline/core/random.h"
#include "pipeline/core/rigid.h"

namespace recon {

void RansacOptions::Describe(OptionVisitor& v) {
  v.Field("confidence", &confidence,
          Range(0.5, 0.999999).Doc("probability p that some drawn sample is all inliers, sets the sample count"));
  v.Field("max_iterations", &max_iterations, Range(1, 1e6).Doc("cap on the 3-point samples drawn, count"));
  v.Field("precheck_tolerance", &precheck_tolerance,
          Range(0, 1).Doc("allowed change of a pairwise sample distance between the frames, absolute part, m"));
  v.Field("precheck_relative", &precheck_relative,
          Range(0, 1).Doc("allowed change of a pairwise sample distance, relative part, fraction of the distance"));
  v.Field("min_sample_spread", &min_sample_spread,
          Range(0, 10).Doc("least distance between sample points and least height of the sample triangle, m"));
  v.Field("inlier_distance", &inlier_distance,
          Range(1e-4, 10).Doc("3D inlier threshold at 1 m depth, m; grows with the depth noise model beyond"));
  v.Field("inlier_reprojection", &inlier_reprojection,
          Range(0.1, 1000).Doc("inlier threshold on the reprojection error into frame i, px"));
  v.Field("min_inliers", &min_inliers, Range(3, 1e6).Doc("fewer inliers than this and the fit fails, count"));
  v.Field("refit_rounds", &refit_rounds, Range(0, 100).Doc("refits on all inliers after the sampling, count"));
}

void RansacOptions::Check() const {
  CheckSpecs(*this);
}

bool PairwiseDistancesAgree(const Eigen::Vector3d a[3], const Eigen::Vector3d b[3], double tolerance,
                            double relative) {
  constexpr int kPairs[3][2] = {{0, 1}, {0, 2}, {1, 2}};
  for (const auto& pair : kPairs) {
    const double da = (a[pair[0]] - a[pair[1]]).norm();
    const double db = (b[pair[0]] - b[pair[1]]).norm();
    // Written so that a NaN distance fails the check.
    if (!(std::abs(da - db) <= tolerance + relative * std::max(da, db))) return false;
  }
  return true;
}


namespace {

// Variance of a residual T p_j - p_i, each point with isotropic noise noise.Sigma(its depth): the
// rotation keeps p_j's noise isotropic, so the two variances add.
double ResidualVariance(const Correspondence& c, const DepthNoise& noise) {
  const double si = noise.Sigma(c.p_i.z()), sj = noise.Sigma(c.p_j.z());
  return si * si + sj * sj;
}


// Three distinct indices in [0, n), n >= 3.
void DrawSample(std::mt19937_64& rng, int n, int s[3]) {
  const auto un = static_cast<uint64_t>(n);
  s[0] = static_cast<int>(UniformIndex(rng, un));
  do s[1] = static_cast<int>(UniformIndex(rng, un));
  while (s[1] == s[0]);
  do s[2] = static_cast<int>(UniformIndex(rng, un));
  while (s[2] == s[0] || s[2] == s[1]);
}

// A sample fixes the rotation only if its points are apart and not nearly on a line: every pairwise
// distance and the triangle's smallest height (2 area / longest side) reach `spread`.
bool WellSpread(const Eigen::Vector3d p[3], double spread) {
  const double d01 = (p[0] - p[1]).norm(), d02 = (p[0] - p[2]).norm(), d12 = (p[1] - p[2]).norm();
  const double longest = std::max({d01, d02, d12});
  if (!(std::min({d01, d02, d12}) >= spread) || !(longest > 0)) return false;
  const double twice_area = (p[1] - p[0]).cross(p[2] - p[0]).norm();
  return twice_area > 0 && twice_area / longest >= spread;
}

// Weighted least-squares rigid motion minimising sum_k w_k |p_i,k - (R p_j,k + t)|^2: Umeyama's
// closed form (1991, eqs. 34-41 without scale) with weighted centroids and cross-covariance.
// Eigen::umeyama has no weights. Returns false when the points do not fix a motion.
bool FitRigidWeighted(const std::vector<Correspondence>& c, const std::vector<int>& idx,
                      const std::vector<double>& weight, Eigen::Isometry3d* T) {
  double total = 0;
  Eigen::Vector3d mean_i = Eigen::Vector3d::Zero(), mean_j = Eigen::Vector3d::Zero();
  for (int k : idx) {
    total += weight[k];
    mean_i += weight[k] * c[k].p_i;
    mean_j += weight[k] * c[k].p_j;
  }
  if (!(total > 0)) return false;
  mean_i /= total;
  mean_j /= total;
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (int k : idx) cov += weight[k] * (c[k].p_i - mean_i) * (c[k].p_j - mean_j).transpose();
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(cov, Eigen::ComputeFullU | Eigen::ComputeFullV);
  if (!(svd.singularValues()(1) > 1e-12 * svd.singularValues()(0))) return false;  // collinear
  Eigen::Matrix3d s = Eigen::Matrix3d::Identity();
  if (svd.matrixU().determinant() * svd.matrixV().determinant() < 0) s(2, 2) = -1;  // no reflection
  T->setIdentity();
  T->linear() = svd.matrixU() * s * svd.matrixV().transpose();
  T->translation() = mean_i - T->linear() * mean_j;
  return true;
}

// Inlier count of a hypothesis, and the sum of the inliers' squared residuals relative to their
// thresholds (breaks ties between equal counts).
struct Score {
  int count = 0;
  double cost = 0;
  bool BetterThan(const Score& o) const { return count > o.count || (count == o.count && cost < o.cost); }
};

// What the inlier test needs per correspondence, computed once.
struct InlierTest {
  const std::vector<Correspondence>& c;
  const Intrinsics& K;
  std::vector<double> max_distance2;  // m^2; 0 for unusable points (never inliers)
  double max_reprojection2;           // px^2

  Score Evaluate(const Eigen::Isometry3d& T, std::vector<int>* inliers) const {
    Score s;
    if (inliers) inliers->clear();
    const Eigen::Matrix3d R = T.linear();
    const Eigen::Vector3d t = T.translation();
    for (size_t k = 0; k < c.size(); ++k) {
      const Eigen::Vector3d q = R * c[k].p_j + t;
      const double d2 = (q - c[k].p_i).squaredNorm();
      if (!(d2 < max_distance2[k]) || !(q.z() > 0)) continue;
      // Pixels are undistorted (decode removes distortion), so the pinhole projection applies.
      if (!((K.Project(q) - c[k].uv_i).squaredNorm() < max_reprojection2)) continue;
      ++s.count;
      s.cost += d2 / max_distance2[k];
      if (inliers) inliers->push_back(static_cast<int>(k));
    }
    return s;
  }
};

// N = log(1 - p) / log(1 - w^3), the samples needed to draw an all-inlier one with probability p.
int RequiredSamples(double inlier_ratio, double confidence, int cap) {
  const double w3 = inlier_ratio * inlier_ratio * inlier_ratio;
  if (!(w3 > 0)) return cap;
  if (w3 >= 1) return 1;
  const double n = std::log(1 - confidence) / std::log(1 - w3);
  return n >= cap ? cap : std::max(1, static_cast<int>(std::ceil(n)));
}

// A failed fit keeps what was found (transform, inliers, counts) for the diagnostics.
RigidFit Failed(RigidFit fit, std::string reason) {
  fit.ok = false;
  fit.reason = std::move(reason);
  return fit;
}

}  // namespace

Information6 PointToPointInformation(const std::vector<Correspondence>& c, const std::vector<int>& inliers,
                                     const Eigen::Isometry3d& T_i_j, const DepthNoise& noise) {
  Information6 info = Information6::Zero();
  const Eigen::Matrix3d R = T_i_j.linear();
  for (int k : inliers) {
    // d/d(rho, phi) of T Exp(rho, phi) p = R p + t + R rho + R (phi x p), at zero.
    Eigen::Matrix<double, 3, 6> J;
    J.leftCols<3>() = R;
    J.rightCols<3>() = -R * Skew(c[k].p_j);
    info.noalias() += J.transpose() * J / ResidualVariance(c[k], noise);
  }
  return info;
}

RigidFit EstimateRigidRansac(const std::vector<Correspondence>& c, const Intrinsics& K, const RansacOptions& options,
                             uint64_t seed) {
  RigidFit fit;
  const int n = static_cast<int>(c.size());
  if (n < 3) return Failed(fit, fmt::format("only {} correspondences", n));

  // 3D threshold: inlier_distance at 1 m, scaled beyond by the residual's noise relative to that
  // of two points at 1 m, so that it stays the same number of sigmas at every depth (Nguyen 2012).
  const double sigma1 = options.depth_noise.Sigma(1.0);
  InlierTest test{c, K, std::vector<double>(c.size(), 0.0), options.inlier_reprojection * options.inlier_reprojection};
  std::vector<double> weight(c.size(), 0.0);
  std::vector<char> usable(c.size(), 0);
  for (int k = 0; k < n; ++k) {
    usable[k] = c[k].p_i.allFinite() && c[k].p_j.allFinite() && c[k].uv_i.allFinite() && c[k].p_i.z() > 0 &&
                c[k].p_j.z() > 0;
    if (!usable[k]) continue;
    const double variance = ResidualVariance(c[k], options.depth_noise);
    const double scale = std::max(1.0, std::sqrt(variance / (2 * sigma1 * sigma1)));
    test.max_distance2[k] = std::pow(options.inlier_distance * scale, 2);
    weight[k] = 1.0 / variance;
  }

  std::mt19937_64 rng(seed);
  Score best;
  Eigen::Isometry3d best_T = Eigen::Isometry3d::Identity();
  int needed = options.max_iterations, fitted = 0, degenerate = 0;
  while (fit.iterations < needed) {
    ++fit.iterations;
    int s[3];
    DrawSample(rng, n, s);
    if (!usable[s[0]] || !usable[s[1]] || !usable[s[2]]) {
      ++degenerate;
      continue;
    }
    const Eigen::Vector3d pi[3] = {c[s[0]].p_i, c[s[1]].p_i, c[s[2]].p_i};
    const Eigen::Vector3d pj[3] = {c[s[0]].p_j, c[s[1]].p_j, c[s[2]].p_j};
    if (!WellSpread(pj, options.min_sample_spread)) {
      ++degenerate;
      continue;
    }
    // Pre-check: a rigid motion keeps distances, so an impure sample is usually caught here for the
    // price of six norms instead of a fit and a pass over all correspondences.
    if (!PairwiseDistancesAgree(pi, pj, options.precheck_tolerance, options.precheck_relative)) {
      ++fit.rejected_by_precheck;
      continue;
    }
    Eigen::Matrix3d src, dst;
    for (int m = 0; m < 3; ++m) {
      src.col(m) = pj[m];
      dst.col(m) = pi[m];
    }
    const Eigen::Isometry3d T(Eigen::umeyama(src, dst, false));
    ++fitted;
    const Score score = test.Evaluate(T, nullptr);
    if (score.BetterThan(best)) {
      best = score;
      best_T = T;
      needed = std::min(needed, RequiredSamples(static_cast<double>(best.count) / n, options.confidence,
                                                options.max_iterations));
    }
  }
  if (fitted == 0)
    return Failed(fit, fmt::format("no 3-point sample passed the spread and pairwise-distance checks in {} draws "
                                   "({} degenerate, {} rejected by the pre-check)",
                                   fit.iterations, degenerate, fit.rejected_by_precheck));

  // Refit on all inliers; weighting by 1 / sigma^2 makes it the maximum-likelihood motion under the
  // depth noise model (measured more accurate than the unweighted fit: see the tests' report).
  fit.T_i_j = best_T;
  test.Evaluate(fit.T_i_j, &fit.inliers);
  std::vector<int> refit_inliers;
  for (int round = 0; round < options.refit_rounds && static_cast<int>(fit.inliers.size()) >= 3; ++round) {
    Eigen::Isometry3d T;
    if (!FitRigidWeighted(c, fit.inliers, weight, &T)) break;
    test.Evaluate(T, &refit_inliers);
    if (refit_inliers.size() < 3) break;
    const bool converged = refit_inliers == fit.inliers;
    fit.T_i_j = T;
    fit.inliers.swap(refit_inliers);
    if (converged) break;
  }

  const int count = static_cast<int>(fit.inliers.size());
  if (count < options.min_inliers)
    return Failed(fit, fmt::format("only {} inliers of {} correspondences (min_inliers {})", count, n,
                                   options.min_inliers));
  double sum2 = 0;
  for (int k : fit.inliers) sum2 += (fit.T_i_j * c[k].p_j - c[k].p_i).squaredNorm();
  fit.rmse = std::sqrt(sum2 / count);
  fit.information = PointToPointInformation(c, fit.inliers, fit.T_i_j, options.depth_noise);
  fit.ok = true;
  return fit;
}

}  // namespace recon
