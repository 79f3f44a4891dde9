// Pairwise 3D registration of two keyframe clouds (global registration when there is no usable
// guess, then ICP), and the rule that combines a pair's 2D and 3D estimates.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "pipeline/core/edge.h"
#include "stages/features/cloud_features.h"
#include "stages/registration/global_registration.h"
#include "stages/registration/icp.h"
#include "stages/registration/register_2d.h"

namespace recon {

struct Register3DResult {
  Edge edge;             // method "3d"; diagnostics: init, global and ICP figures
  double global_ms = 0;  // timings (not cached)
  double icp_ms = 0;
};

// Registers cloud j to cloud i. With `init` (a 2D estimate or a prediction) ICP starts from it, and
// global registration runs only if that ICP fails its gates; without `init` (or with
// `global_first`) global registration gives the start.
Register3DResult Register3D(const CloudFeatures& ci, const CloudFeatures& cj, const std::optional<PosePrediction>& init,
                            bool global_first, const GlobalOptions& global, const IcpOptions& icp, uint64_t seed);

// When a pair's 2D and 3D estimates agree.
struct CombineOptions {
  double agree_translation = 0.03;  // m
  double agree_rotation_deg = 2.0;  // degrees
  bool fuse = true;                 // agreeing estimates: fuse them weighted by their information (else take 3d)
  bool calibrate_2d = true;         // re-fuse agreeing pairs with calibrated covariances (Calibrate2dVariance)
  double variance_factor_3d = 0.2;  // the 3D covariance's calibration factor (ICP's claimed sigma is ~2.2x its error)
  int calibration_min_pairs = 20;   // fewer agreeing pairs: 2D factor 1
};

// The information-weighted mean of two estimates of one relative pose (a single Gauss-Newton step on
// the tangent space at `a`): T = a Exp((Ia + Ib)^-1 Ib Log(a^-1 b)), information Ia + Ib.
Edge FuseEstimates(const Edge& a, const Edge& b);

// The pair's selected edge: both ok and agreeing -> the 3D estimate (ICP refined from the 2D guess),
// fused with the 2D one when `fuse`;
// disagreeing -> the one whose transform aligns the clouds better (fitness, then RMSE); one failed ->
// the other; both failed -> a failed edge with both reasons. The edge keeps both estimates
// (estimate_2d, estimate_3d) and which case it was (combination, with a note saying why).
Edge CombineEstimates(const Edge& e2d, const Edge& e3d, const CloudFeatures& ci, const CloudFeatures& cj,
                      const CombineOptions& options);

// One pair's agreeing 2D and 3D estimates, as CombineEstimates recorded them.
struct AgreeingPair {
  Eigen::Isometry3d T2d, T3d;
  Information6 info2d, info3d;
};

// The pair's agreeing estimates from a combined edge (combination kAgree), if any.
std::optional<AgreeingPair> AgreeingPairOf(const Edge& combined);

// The factor s >= 1 by which the 2D covariances must grow for the 2D-3D differences d of a session's
// agreeing pairs to be as large as their covariances say: median over pairs of
// d^T (s C2d + f3 C3d)^-1 d = the chi-square(6) median, f3 = `factor_3d`. The reprojection
// information treats every match as independent; on real sensors their errors are shared (rolling
// shutter, depth distortion) and the 2D estimate claims ~6x too small a sigma (docs/registration.md).
// The excess is blamed on 2D only while neither path is biased: when the mean difference is
// significant (Hotelling T^2 above the chi-square(6) 99.9% quantile) the factor stays 1, as it does
// when the differences are already within the covariances or there are fewer than `min_pairs` pairs.
struct Calibration2d {
  double factor = 1;       // the 2D covariance factor s
  double bias_t2 = 0;      // Hotelling T^2 of the mean 2D-3D difference
  size_t pairs = 0;        // agreeing pairs used
  bool too_few = false;    // fewer than min_pairs: the 2D information could not be checked
  std::string reason;      // why the factor is what it is
};
Calibration2d Calibrate2dVariance(const std::vector<AgreeingPair>& pairs, double factor_3d, size_t min_pairs);

// Re-fuses a combined edge's agreeing estimates with the 2D and 3D informations divided by their
// factors; `edge` unchanged when its path is not an agreement.
void RefuseCombined(double factor_2d, double factor_3d, Edge* edge);

// A combined edge's agreeing pair as its 3D estimate (ICP refined from the 2D guess) with the 3D
// information alone: for sessions with too few agreeing pairs to check the 2D information, which on
// real data claims ~40x too small a variance (docs/registration.md) and would otherwise hold such an
// edge rigid in the pose graph. `edge` unchanged when its path is not an agreement.
void UseThreeDOfAgreement(Edge* edge);

}  // namespace recon
