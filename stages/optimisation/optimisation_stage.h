// The optimisation stage: the keyframe pose graph (odometry between consecutive keyframes composed
// from the frame-to-frame chain, broken stretches as `broken` edges, verified loops) optimised with
// Ceres, and every frame re-anchored to the keyframes around it afterwards. One cached item per session, keyed by
// the graph itself and the optimiser options.
#pragma once

#include <vector>

#include "pipeline/stage/context.h"
#include "stages/loop_closure/loop_closure_stage.h"
#include "stages/optimisation/optimiser.h"
#include "stages/optimisation/pose_graph.h"
#include "stages/registration/registration_stage.h"

namespace recon {

struct OptimisationInputs {
  const SessionInfo& session;  // its IMU samples, for the gravity factors
  const Odometry& odometry;
  const LoopClosureResult& loops;
};

// What the optimisation produces.
struct OptimisationResult {
  PoseGraph initial_graph;
  PoseGraph graph;                 // optimised
  nlohmann::json summary;          // what the optimiser reported (cost, iterations, pruned edges), as cached
  // Every frame's pose after optimisation: keyframes from the graph, the others re-anchored to the
  // keyframes on both sides (anchoring.h).
  std::vector<StampedPose> trajectory;
};

class OptimisationStage {
 public:
  static constexpr const char* kName = "optimisation";
  static constexpr int kVersion = 1;

  OptimisationStage(RunContext* ctx, const OptimisationInputs& in, const OptimiserOptions& options);

  OptimisationResult Run();

 private:
  void BuildGraph();
  // The roll/pitch edges of optimisation.gravity_factors (BuildGravityEdge), into initial_.
  void AddGravityEdges();
  std::vector<StampedPose> Trajectory() const;

  RunContext* ctx_;
  const SessionInfo* session_;
  const Odometry* registration_;
  const LoopClosureResult* loops_;
  nlohmann::json gravity_;  // what AddGravityEdges did (edges, skipped, reason), for the summary
  OptimiserOptions options_;
  std::vector<StampedPose> odometry_;
  PoseGraph initial_, optimised_;
  nlohmann::json summary_;
};

// Covariance-propagating composition of a chain of relative poses (each with its information) into
// one edge: T = T_1 T_2 ... T_n, information (sum_k Ad_k Sigma_k Ad_k^T)^-1 with Ad_k the adjoint that
// moves edge k's right perturbation to the end of the chain (edge.h's convention).
Information6 ComposeInformation(const std::vector<Eigen::Isometry3d>& chain, const std::vector<Information6>& info);

// The odometry between each two consecutive keyframes a < b (session frames, in time order): the chain's
// edges from b back to a,
// composed with their informations. A step-over edge (k-2, k) is the measurement of that span, so the
// frame it skipped is not on the path; when it skips keyframe a itself, the span starts with
// T_a_k = T_{k-2,a}^-1 T_{k-2,k} and the covariances of both. `broken` when any edge used is.
struct SpanEdge {
  Eigen::Isometry3d T_a_b = Eigen::Isometry3d::Identity();
  Information6 information = Information6::Zero();
  bool broken = false;
};
std::vector<SpanEdge> ComposeSpans(const Odometry& odometry, const std::vector<size_t>& keyframes);

}  // namespace recon
