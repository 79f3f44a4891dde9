// Trust voting between the relative-pose estimates of one frame pair (2D, 3D, IMU): when all three
// agree, the output lies between them, weighted by each method's accuracy; when one disagrees and the
// other two agree, it is discarded; when all three disagree, the IMU is trusted over a short gap and
// the 3D registration over a long one (the IMU drifts, 3D registration does not). The weighting is the
// information-weighted mean on the tangent space (the maximum-likelihood fusion of Gaussian
// measurements, e.g. Barfoot, "State Estimation for Robotics", sec. 7.3.5).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <optional>
#include <string>
#include <vector>

#include "pipeline/config/options.h"
#include "pipeline/core/edge.h"

namespace recon {

// One relative-pose estimate for the pair.
struct Estimate {
  Eigen::Isometry3d T_i_j = Eigen::Isometry3d::Identity();  // camera j into camera i
  Information6 information = Information6::Zero();         // edge.h convention
  std::string source;  // "2d", "3d" or "imu"
  double quality = 1;  // in [0, 1]: 3D fitness, 2D inlier ratio; the IMU's is not used
};

// Options of the vote (YAML section `vote`).
struct VoteOptions {
  double agree_translation = 0.03;  // m, two estimates agree when T_a^-1 T_b moves less than this ...
  double agree_rotation_deg = 2.0;  // deg, ... and rotates less than this
  double mahalanobis_gate = 0;      // > 0: agree instead when d^2 = xi^T (S_a + S_b)^-1 xi <= gate (6 dof chi^2,
                                    // e.g. 16.8 for 99%); 0: the metric thresholds above
  double imu_gap_seconds = 1.0;     // s, the IMU alone is trusted while vision has failed for at most this long
  double min_fitness_3d = 0.5;      // a 3D estimate is a fallback only with at least this quality
  double min_quality_2d = 0.3;      // a 2D estimate is a fallback (two-estimate case) only with this quality

  void Describe(OptionVisitor& v);
  // Throws OptionError(field, message): thresholds > 0, qualities in [0, 1].
  void Check() const;
};

// The outcome of the vote.
struct VoteResult {
  bool ok = false;                                          // false: broken, no trusted estimate
  Eigen::Isometry3d T_i_j = Eigen::Isometry3d::Identity();
  Information6 information = Information6::Zero();         // of T_i_j (sum of the used informations)
  std::string rule;    // all_agree | drop_<source> | imu_short_gap | 3d_fallback | 2d_fallback | single | broken
  std::string reason;  // one line: which agreed, the disagreement figures
  std::vector<std::string> used;  // sources that make up T_i_j
};

// Votes over the estimates present (nullopt = that estimator gave nothing). `gap_seconds` is the time
// since the last good vision pair, this pair's dt included. Rules:
//   three present: all agree -> all_agree (fused); exactly one disagrees with two that agree ->
//     drop_<it> (the two fused); when agreement is not transitive (a~b, b~c, a!~c), the one of a, c
//     farther from b (in units of the thresholds) is dropped; none agree -> imu_short_gap when
//     gap_seconds <= imu_gap_seconds, else 3d_fallback when the 3D quality >= min_fitness_3d, else broken.
//   two present: agree -> all_agree (fused); disagree -> imu_short_gap when the IMU is one of them and
//     the gap is short; else the vision estimate(s) passing their minimum quality (3D: min_fitness_3d,
//     2D: min_quality_2d), the higher quality if both -> 3d_fallback / 2d_fallback; else broken.
//     (With two, a disagreement cannot say which is wrong, so a passable 2D estimate may stand.)
//   one present: that one, rule single (the caller decides whether a lone IMU estimate is a broken edge).
//   none: broken.
// Fallback and IMU results keep the chosen estimate's own information.
VoteResult Vote(const std::optional<Estimate>& e2d, const std::optional<Estimate>& e3d,
                const std::optional<Estimate>& imu, double gap_seconds, const VoteOptions& options);

// Whether two estimates agree under the options (exposed for diagnostics and tests).
bool Agree(const Estimate& a, const Estimate& b, const VoteOptions& options);

// The information-weighted mean of estimates on the tangent space at the first, iterated to the fixed
// point: xi_k = (R_0^T (t_k - t_0), Log(R_0^T R_k)) to first order the right perturbation of edge.h;
// the information of the result is the sum. Zero informations count as a tiny equal weight.
Estimate Fuse(const std::vector<Estimate>& estimates);

}  // namespace recon
