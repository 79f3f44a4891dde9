// The ba stage: keyframe bundle adjustment after the pose graph
// (bundle_adjustment.h). Landmark tracks come from ORB matches between
// covisible keyframes (each keyframe with the next few) and across the loops
// the optimisation kept, matched within windows predicted by the optimised
// poses; the refined keyframes then carry every frame with them (anchoring.h).
// One cached item per session, keyed by the options, the keyframes' feature
// keys and the optimised pose graph.
#pragma once

#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include <string>
#include <vector>

#include "pipeline/core/depth_noise.h"

#include "pipeline/config/options.h"
#include "pipeline/stage/context.h"
#include "stages/features/features_stage.h"
#include "stages/loop_closure/loop_closure_stage.h"
#include "stages/optimisation/optimisation_stage.h"
#include "stages/registration/matching.h"
#include "stages/registration/registration_stage.h"

namespace recon {

// Options of the ba stage (YAML section "ba").
struct BaOptions {
  DepthNoise depth_noise;  // the session's depth noise model (set by the pipeline from the session; not an option)
  std::string mode = "global";  // off | local | global | both (local windows, then global)
  int window = 10;              // keyframes per local window (windows overlap by half)
  int covisible = 3;            // each keyframe is matched with this many following keyframes
  double match_radius = 10;     // px: a feature is matched within this of where the
                                // optimised poses put it
  double pixel_sigma = 1.0;     // px, keypoint position noise at pyramid level 0 (level l: times
                                // features.scale_factor^l, the keypoint's scale)
  bool depth_residual = true;   // also weigh each observation's measured depth (Kinect noise model)
  int min_observations = 30;    // landmark observations a keyframe needs to be adjusted by them
                                // (ORB-SLAM2's tracking minimum of 30 inliers, Mur-Artal & Tardos
                                // 2017): fewer, and the calibration probe holds it; a median below
                                // this skips the session
  int rounds = 2;               // solves per problem, chi2 outliers removed between them
  int max_iterations = 30;      // Levenberg-Marquardt iterations per solve

  void Describe(OptionVisitor& v);
  void Check() const;
};

struct BaInputs {
  const FeaturesStage& features;
  const Odometry& odometry;                // the frame order of the trajectory
  const OptimisationResult& optimisation;  // the keyframe poses and the loops
                                           // kept, the full-rate trajectory
};

struct BaConfig {
  BaOptions ba;
  MatchOptions matching;      // descriptor gates (distance, ratio, mutual) of the
                              // track matches
  double scale_factor = 1.2;  // features.scale_factor: pixel noise per pyramid level
};

struct BaResult {
  std::vector<int> keyframes;                         // session frame indices (the pose graph's nodes)
  std::vector<Eigen::Isometry3d> poses;               // world_from_cam of each after adjustment
  std::vector<StampedPose> trajectory;                // every frame, anchored to the adjusted keyframes
  nlohmann::json summary = nlohmann::json::object();  // as cached: landmarks, observations, RMS,
                                                      // outliers
};

class BaStage {
 public:
  static constexpr const char* kName = "ba";
  static constexpr int kVersion = 1;

  BaStage(RunContext* ctx, const BaInputs& in, const BaConfig& config);

  BaResult Run();

 private:
  RunContext* ctx_;
  const FeaturesStage* features_;
  const Odometry* odometry_;
  const OptimisationResult* optimisation_;
  BaConfig config_;
};

}  // namespace recon
