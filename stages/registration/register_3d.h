// Pairwise 3D registration of two keyframe clouds (global registration when there is no usable
// guess, then ICP), and the rule that combines a pair's 2D and 3D estimates.
#pragma once

#include <optional>
#include <string>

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
};

// The information-weighted mean of two estimates of one relative pose (a single Gauss-Newton step on
// the tangent space at `a`): T = a Exp((Ia + Ib)^-1 Ib Log(a^-1 b)), information Ia + Ib.
Edge FuseEstimates(const Edge& a, const Edge& b);

// The pair's selected edge: both ok and agreeing -> the 3D estimate (ICP refined from the 2D guess),
// fused with the 2D one when `fuse`;
// disagreeing -> the one whose transform aligns the clouds better (fitness, then RMSE); one failed ->
// the other; both failed -> a failed edge with both reasons. diagnostics["path"] says which and why,
// diagnostics["2d"] / ["3d"] summarise both estimates.
Edge CombineEstimates(const Edge& e2d, const Edge& e3d, const CloudFeatures& ci, const CloudFeatures& cj,
                      const CombineOptions& options);

// A compact JSON summary of an edge (ok, reason, T, information, inliers, rmse and key diagnostics).
nlohmann::json EdgeSummary(const Edge& e);

}  // namespace recon
