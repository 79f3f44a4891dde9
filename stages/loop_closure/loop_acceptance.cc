#include "stages/loop_closure/loop_acceptance.h"

#include <algorithm>

#include <fmt/format.h>

#include <cmath>
#include <optional>

#include "pipeline/core/depth_noise.h"
#include "pipeline/core/rigid.h"

namespace recon {

void LoopAcceptanceOptions::Describe(OptionVisitor& v) {
  v.Field("strict_2d_min_inliers", &strict_2d_min_inliers,
          Range(3, 1e6).Doc("a loop with only a 2D estimate needs this many RANSAC inliers, count"));
  v.Field("strict_2d_min_inlier_ratio", &strict_2d_min_inlier_ratio,
          Range(0, 1).Doc("and this fraction of its correspondences as inliers, 1"));
  v.Field("strict_3d_min_fitness", &strict_3d_min_fitness,
          Range(0, 1).Doc("a loop with only a 3D estimate needs this ICP fitness, fraction of source points"));
  v.Field("strict_3d_max_rmse_ratio", &strict_3d_max_rmse_ratio,
          Range(0, 100).OpenMin().Doc("and an inlier RMSE at most this multiple of the noise model's, 1"));
  v.Field("consistency", &consistency,
          Any().Doc("each loop against the odometry's covariance, then the largest pairwise consistent set (PCM)"));
  v.Field("consistency_confidence", &consistency_confidence,
          Range(0, 1).OpenMin().OpenMax().Doc("a cycle is consistent below this chi-square(6) quantile, probability"));
}

void LoopAcceptanceOptions::Check() const { CheckSpecs(*this); }

double ExpectedAlignedRmse(double voxel, double sigma_i, double sigma_j) {
  return std::sqrt(voxel * voxel / 6.0 + sigma_i * sigma_i + sigma_j * sigma_j);
}

double ExpectedIcpRmse(const CloudFeatures& ci, const CloudFeatures& cj, const IcpOptions& icp) {
  double voxel = std::max(ci.voxel_size, cj.voxel_size);
  if (!icp.voxel_levels.empty()) voxel = std::max(voxel, *std::min_element(icp.voxel_levels.begin(), icp.voxel_levels.end()));
  return ExpectedAlignedRmse(voxel, DepthSigmaRms(ci.points, icp.depth_noise), DepthSigmaRms(cj.points, icp.depth_noise));
}

double DepthSigmaRms(const std::vector<Eigen::Vector3f>& points_in_camera, const DepthNoise& noise) {
  if (points_in_camera.empty()) return 0;
  double sum = 0;
  for (const Eigen::Vector3f& p : points_in_camera) {
    const double s = noise.Sigma(p.z());
    sum += s * s;
  }
  return std::sqrt(sum / static_cast<double>(points_in_camera.size()));
}

namespace {

LoopVerdict Accept(const char* rule) {
  LoopVerdict v;
  v.accepted = true;
  v.rule = rule;
  return v;
}

LoopVerdict Reject(const char* kind, std::string reason) {
  LoopVerdict v;
  v.kind = kind;
  v.reason = std::move(reason);
  return v;
}

// 2D-only: the pose must rest on many matches and explain most of them. Chance does not produce
// 40 inliers (a wrong pose puts a random correspondence inside the 2 cm inlier sphere with
// probability ~1e-4 against a ~1 m^3 frustum); repeated texture does, and then the wrong pose
// explains only the repeated part of the matches: hence a count and a ratio.
LoopVerdict Strict2d(const PairEstimate& e, const LoopAcceptanceOptions& o) {
  const double ratio = e.quality.value_or(0.0);
  if (e.inliers < o.strict_2d_min_inliers)
    return Reject(kRejectStrict2d,
                  fmt::format("below the strict 2d test: {} inliers < {}", e.inliers, o.strict_2d_min_inliers));
  if (ratio < o.strict_2d_min_inlier_ratio)
    return Reject(kRejectStrict2d, fmt::format("below the strict 2d test: inlier ratio {:.2f} < {:.2f}", ratio,
                                               o.strict_2d_min_inlier_ratio));
  return Accept(kRuleStrict2d);
}

// 3D-only: most of the cloud must find a partner, at distances the sensor and the voxel grid explain.
LoopVerdict Strict3d(const PairEstimate& e, const LoopAcceptanceOptions& o, double expected_rmse) {
  const double fitness = e.quality.value_or(0.0);
  if (fitness < o.strict_3d_min_fitness)
    return Reject(kRejectStrict3d,
                  fmt::format("below the strict 3d test: fitness {:.3f} < {:.3f}", fitness, o.strict_3d_min_fitness));
  const double max_rmse = o.strict_3d_max_rmse_ratio * expected_rmse;
  if (e.rmse > max_rmse)
    return Reject(kRejectStrict3d,
                  fmt::format("below the strict 3d test: rmse {:.4f} m > {:.4f} m ({:g} x the {:.4f} m the noise "
                              "model expects)",
                              e.rmse, max_rmse, o.strict_3d_max_rmse_ratio, expected_rmse));
  return Accept(kRuleStrict3d);
}

}  // namespace

LoopVerdict JudgeVerification(const Edge& verified, const LoopAcceptanceOptions& options,
                              const std::function<double()>& expected_rmse_3d) {
  if (!verified.ok) return Reject(kRejectVerification, "verification failed: " + verified.reason);
  const std::optional<PairEstimate> e2 = SubEstimate(verified, "2d"), e3 = SubEstimate(verified, "3d");
  const bool ok2 = e2 && e2->ok, ok3 = e3 && e3->ok;
  if (verified.combination == Combination::kAgree) return Accept(kRuleAgree);
  if (ok2 && ok3) {
    // Both estimates, not agreeing (CombineEstimates' disagree case): at least one is wrong, and
    // which one is not something the clouds' fitness can tell reliably.
    const Eigen::Isometry3d diff = e2->T_i_j.inverse() * e3->T_i_j;
    return Reject(kRejectDisagree,
                  fmt::format("2d and 3d disagree: {:.2f} m / {:.1f} deg", TranslationM(diff), RotationDeg(diff)));
  }
  if (ok2) return Strict2d(*e2, options);
  if (ok3) return Strict3d(*e3, options, expected_rmse_3d());
  return Reject(kRejectVerification, "verification failed: no usable estimate");
}

}  // namespace recon
