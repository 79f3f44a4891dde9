// The registration stage (odometry): consecutive frame pairs registered in order, each predicted
// from the IMU or the constant-velocity model of the pairs before it, and chained into a trajectory.
// A pair's cache key holds its two feature keys, the options and the prediction it started from, so
// a pair is recomputed exactly when something it depends on changed.
//
// With fusion (registration.fusion: three independent estimates voting) each pair's 2D and 3D estimates and
// the IMU's (ImuOdometry: preintegration from the chain's state, calibrated from the chain itself)
// go through the trust vote (stages/imu/trust_vote.h); the chain follows the vote, and a pair that
// vision cannot measure is bridged by a `broken` edge carrying the IMU's estimate and covariance.
// The vote is not cached: it is cheap and depends on the chain, not only on the pair.
#pragma once

#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "pipeline/config/options.h"
#include "pipeline/core/camera.h"
#include "pipeline/core/edge.h"
#include "pipeline/stage/context.h"
#include "stages/decode/session.h"
#include "stages/features/features_stage.h"
#include "stages/features/cloud_stage.h"
#include "stages/imu/imu_calibration.h"
#include "stages/imu/trust_vote.h"
#include "stages/registration/imu_odometry.h"
#include "stages/registration/register_2d.h"
#include "stages/registration/register_3d.h"

namespace recon {

// Options of the registration stage (YAML section "registration"; matching and RANSAC have their
// own sections "matching" and "ransac").
struct RegistrationOptions {
  std::string mode = "auto";                   // auto (combined; 2d for stereo) | 2d | 3d (global registration + ICP) | combined (both, then CombineEstimates)
  std::string prediction = "auto";             // auto (imu when the session has one, else motion) | imu | motion | none
  bool window_matching = true;                 // match within the predicted window when there is a prediction
  std::string second_neighbour = "on_failure";  // also register (i, i+2): on_failure | always | never
  std::string fusion = "auto";                 // auto (vote when the session has a gyro) | vote | none: three-way
                                               // trust vote of 2D, 3D and the preintegrated IMU per pair
  double broken_sigma_translation = 0.5;       // m, standard deviation given to a bridged (broken) edge
  double broken_sigma_rotation_rad = 0.5;          // rad, standard deviation given to a bridged (broken) edge
  double gravity_window = 1.0;                 // s of IMU data averaged for the initial gravity direction
  int seed = 0;                                // part of every pair's cache key, which seeds its RANSAC
  RefineOptions refine;                        // reprojection refinement of each RANSAC pose
  CombineOptions combine;                      // when 2d and 3d estimates agree

  void Describe(OptionVisitor& v);
  void Check() const;
};

// The IMU's estimate of one chain step (frame k-1 to k), for IMU factors in the pose graph.
struct ImuStep {
  bool ok = false;
  int i = -1, j = -1;                                        // session frame indices
  Eigen::Isometry3d T_i_j = Eigen::Isometry3d::Identity();
  Information6 information = Information6::Zero();
};

// The IMU parts of the configuration the stage uses when it fuses (YAML sections imu, imu_calibration, vote).
struct FusionConfig {
  ImuOptions imu;
  ImuCalibrationOptions calibration;
  VoteOptions vote;
};

// What registration reads: the session (timestamps, IMU) and the two feature stages.
struct RegistrationInputs {
  const SessionInfo& session;
  const FeaturesStage& features;
  const CloudStage& clouds;
};

// Every option section the stage uses (registration, matching, ransac, global, icp; imu,
// imu_calibration and vote when it fuses).
struct RegistrationConfig {
  RegistrationOptions registration;
  MatchOptions matching;
  RansacOptions ransac;
  GlobalOptions global;
  IcpOptions icp;
  FusionConfig fusion;
};

// What registration produces: the odometry.
struct Odometry {
  // Every registered pair in order, failed ones included.
  std::vector<Edge> edges;
  // The chain the trajectory follows: one edge per frame after the first (ok, a step over a bad
  // frame, or a `broken` bridge from the prediction).
  std::vector<Edge> chain;
  // The session frame indices the trajectory covers (the frames with features), in time order.
  std::vector<size_t> frames;
  // world_from_cam of each of those frames (the first frame is the world).
  std::vector<StampedPose> trajectory;
  // Whether the trust vote ran (registration.fusion resolved for this session).
  bool fused = false;
  // One per frame after the first when fused (empty otherwise): the IMU's estimate of that chain step.
  std::vector<ImuStep> imu_steps;
};

class RegistrationStage {
 public:
  static constexpr const char* kName = "registration";
  // 2: pair entries carry the information of their 2d / 3d sub-estimates (for the vote).
  // 3: ICP's normal equations summed in fixed chunks (parallel): estimates differ in the last bits.
  static constexpr int kVersion = 3;

  RegistrationStage(RunContext* ctx, const RegistrationInputs& in, const RegistrationConfig& config);

  // Whether the options need 3D features at all.
  static bool Uses3d(const RegistrationOptions& options) { return options.mode != "2d"; }
  // registration.mode with auto resolved for the session: combined, or 2d for a stereo session, whose
  // dense depth (semi-global matching) has spatially correlated errors that bias ICP (docs/stereo.md).
  static std::string ResolvedMode(const RegistrationOptions& options, const SessionInfo& session) {
    if (options.mode != "auto") return options.mode;
    return session.stereo ? "2d" : "combined";
  }

  // Registers every consecutive pair (and the second neighbours asked for), in order.
  Odometry Run();

  // One shard's pairs (`recon run --pairs A:B`): the consecutive pairs (and second neighbours) whose
  // later frame is a session frame in [first, end), each registered and cached as Run() would, without
  // the chain (the result has edges only). Possible only when no pair depends on the chain before it:
  // registration.prediction none and no IMU fusion; otherwise a UsageError says why.
  Odometry RunPairs(size_t first, size_t end);
  // Why the pairs of `session` cannot be registered apart with `options` (RunPairs), or nullopt.
  static std::optional<std::string> WhyNotPairwise(const RegistrationOptions& options, const SessionInfo& session);
  // Whether the registration fuses the IMU (registration.fusion vote, or auto with a gyro).
  static bool Fuses(const RegistrationOptions& options, const SessionInfo& session);

 private:
  std::optional<PosePrediction> Predict(size_t from, size_t to) const;
  Edge Pair(size_t a, size_t b, const std::optional<PosePrediction>& prediction, class SequentialStats* stats);
  Edge Bridge(size_t k, const Edge& failed, const std::optional<PosePrediction>& prediction) const;
  void RunFused(class SequentialStats* stats);
  void RunVisionOnly(class SequentialStats* stats);
  // After poses_[k] is set: makes it rigid and derives velocities_[k].
  void SettleStep(size_t k);

  RunContext* ctx_;
  const SessionInfo* session_;
  const FeaturesStage* features_;
  const CloudStage* clouds_;
  RegistrationOptions options_;
  MatchOptions match_;
  RansacOptions ransac_;
  GlobalOptions global_;
  IcpOptions icp_;
  std::string canonical_;
  bool use_imu_ = false;
  FusionConfig fusion_;
  bool fuse_ = false;
  std::unique_ptr<ImuOdometry> imu_odometry_;
  std::vector<ImuStep> imu_steps_;
  std::map<std::string, int> vote_rules_;
  size_t failed_ = 0, stepped_ = 0, bridged_ = 0;
  Calibration2d calibration_;  // of the combined chain's 2D covariances
  Information6 broken_info_ = Information6::Zero();
  Eigen::Vector3d gravity_ = Eigen::Vector3d::Zero();

  std::vector<Eigen::Isometry3d, Eigen::aligned_allocator<Eigen::Isometry3d>> poses_;  // per features frame
  std::vector<Eigen::Vector3d> velocities_;                                             // world, m/s
  std::vector<Edge> edges_, odometry_;
  std::vector<double> match_ms_, ransac_ms_, global_ms_, icp_ms_;
  nlohmann::json timings_ = nlohmann::json::array();  // per computed pair, for run.json (not cached: timings vary)
};

}  // namespace recon
