// One rigid transform that places a whole chain of poses (a session's own trajectory) among fixed
// poses (a saved map's keyframes), from relative measurements between a fixed pose and a chain pose:
// the pose graph of localisation when the chain is held rigid. Each measurement T_i_j relates the
// fixed world_from_i and the chain pose world_from_chain * chain_from_j; the transform minimises the
// sum of their whitened residuals (the pose-graph edge residual, with a Huber loss against a
// measurement that is still wrong after the consensus test).
//
// Why rigid: a session localised through a few placements at one end of its trajectory has no
// evidence about its own drift; a pose graph that lets it bend fits the placements' noise instead
// and distorts a trajectory whose own shape is better than the placements (measured on TUM fr3/teddy
// halves: own ATE 0.006 m became 0.019 m).
#pragma once

#include <Eigen/Geometry>

#include <string>
#include <vector>

#include "pipeline/core/edge.h"

namespace recon {

struct RigidPlacementTerm {
  Eigen::Isometry3d world_from_i = Eigen::Isometry3d::Identity();  // fixed
  Eigen::Isometry3d chain_from_j = Eigen::Isometry3d::Identity();  // a pose of the chain, in its own frame
  Eigen::Isometry3d T_i_j = Eigen::Isometry3d::Identity();         // measured (points of j into i's frame)
  Information6 information = Information6::Identity();
};

struct RigidPlacementResult {
  bool ok = false;
  std::string message;
  Eigen::Isometry3d world_from_chain = Eigen::Isometry3d::Identity();
  double initial_cost = 0, final_cost = 0;
  std::vector<double> chi;  // per term at the solution: the whitened residual's norm
};

// `start` is the initial world_from_chain; `huber_chi` where the loss bends (whitened units; <= 0: none).
RigidPlacementResult FitRigidPlacement(const std::vector<RigidPlacementTerm>& terms, const Eigen::Isometry3d& start,
                                       double huber_chi);

}  // namespace recon
