// The three-way trust vote (stages/imu/trust_vote.h) applied to one registered frame pair: the 2D and
// 3D estimates read back from the pair's edge, the IMU's from ImuOdometry, and the decision written
// onto the edge (Edge::vote, and the IMU estimate as Edge::imu).
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "pipeline/core/edge.h"
#include "stages/imu/trust_vote.h"
#include "stages/registration/imu_odometry.h"

namespace recon {

// The vision estimates a pair edge carries (combined mode: estimate_2d / estimate_3d; 2d or 3d mode:
// the edge itself). A failed estimate is nullopt. Quality: the 2D inlier ratio, the 3D ICP fitness
// (0 when the estimator recorded none: such an estimate is never a fallback on its own).
struct VisionEstimates {
  std::optional<Estimate> e2d, e3d;
};
VisionEstimates VisionEstimatesOf(const Edge& pair);

// What the vote decided for a pair.
struct PairDecision {
  VoteResult vote;
  bool uses_vision = false;  // the result is made of (or includes) a 2D / 3D estimate
  bool trusted = false;      // at least two estimates agreed (all_agree, drop_*): good for calibration
  // The vision estimates the vote used, fused without the IMU (valid when uses_vision).
  Eigen::Isometry3d vision_T_i_j = Eigen::Isometry3d::Identity();
};

// Votes over the pair's vision estimates and the IMU's; `gap_seconds` as for Vote().
PairDecision DecidePair(const Edge& pair, const ImuPairEstimate& imu, double gap_seconds, const VoteOptions& options);

// The decision as edge->vote and the IMU's estimate as edge->imu.
void RecordDecision(const PairDecision& decision, const ImuPairEstimate& imu, Edge* edge);

}  // namespace recon
