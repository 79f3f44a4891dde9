// Pose-graph optimisation (Ceres, after its examples/slam/pose_graph_3d) with two ways of surviving
// false loop closures: switchable constraints (Suenderhauf & Protzel, "Switchable Constraints for Robust
// Pose Graph SLAM", IROS 2012) and iterative chi2 pruning. Ceres stays inside optimiser.cc.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <cstddef>
#include <string>
#include <vector>

#include "pipeline/config/options.h"
#include "stages/optimisation/pose_graph.h"

namespace recon {

// Options of the optimiser (YAML section `optimisation`).
struct OptimiserOptions {
  std::string loss = "cauchy";       // none | huber | cauchy: robust loss on loop edges only (odometry, broken and
                                     // imu edges are never robustified)
  double loss_scale = 3.0;           // where the loss bends, in units of the whitened residual (chi). Not 1: a
                                     // consistent 6-dof edge has chi2 ~ 6, and Cauchy at 1 trades correct loops
                                     // of chi2 ~ 50 for slack in the odometry (measured: 7 of 40 correct loops
                                     // pruned on a clean graph)
  std::string outlier_rejection = "prune";  // none | switchable | prune (default: the 10k-node / 30k-edge
                                     // graph in 9.1 s against 9.8-10.5 s for switchable, same precision/recall):
                                     // switchable: a switch s in [0, 1] per loop edge scales its residual, with a
                                     // prior residual (1 - s) / switch_prior_sigma (Suenderhauf & Protzel 2012,
                                     // linear switch function); prune: drop loop edges whose chi2 is above
                                     // prune_chi2 and re-optimise, until none is or prune_rounds are done
  double switch_prior_sigma = 0.25;  // standard deviation of the switch prior (dimensionless). A switch settles
                                     // near 1 / (1 + sigma^2 chi2), so it falls below 0.5 at chi2 = 1 / sigma^2:
                                     // 0.25 puts that at 16, prune_chi2's level (sigma 1 switches off correct
                                     // 6-dof loops of chi2 > 1)
  double prune_chi2 = 16.8;          // chi2 of a loop edge above which it is pruned (6 dof, p ~ 0.01)
  int prune_rounds = 3;              // prune-and-re-optimise rounds, at most
  int max_iterations = 100;          // Levenberg-Marquardt iterations per solve, at most
  double function_tolerance = 1e-8;  // a solve ends when |cost change| / cost falls below this
  bool imu_factors = false;          // add an `imu` edge per keyframe span from the preintegrated IMU (when the
                                     // registration fused a gyro IMU; the stage builds them, the optimiser treats
                                     // them as any non-loop edge): the gyro's relative rotation with its information,
                                     // the only way it enters the graph (the vote adds no IMU information). Off by
                                     // default until measured with loop closures (docs/imu.md: blackout ATE 0.0145 m
                                     // off, 0.0065 m on)
  std::string gravity_factors = "auto";  // auto (accelerometer-only sessions) | on | off: a `gravity` edge from
                                     // the first keyframe to every keyframe whose accelerometer window gives a
                                     // plausible gravity direction, constraining the relative roll and pitch
                                     // (rank 2: yaw and translation free). Built by the stage (BuildGravityEdge)
  double gravity_sigma_deg = 3;      // std dev of one window's gravity direction, degrees, at least: a hand-held
                                     // camera's own acceleration (~0.4 m/s^2 on a walk) tilts the mean force by
                                     // ~2-3 deg; a larger spread measured by the vision alignment replaces it. Also
                                     // the most the camera may turn within a window for it to count (quasi-static)
  std::string gravity_alignment = "vision";  // vision: the accelerometer's rotation into the camera and its time
                                     // offset estimated from the visual odometry (accel_alignment.h), edges only
                                     // where it succeeded; declared: session.yaml's cam_from_imu and no offset
  double gravity_max_time_offset = 0.1;  // s: accelerometer time offsets searched in [-max, +max] (5 ms steps)
  double gravity_window = 0.2;       // s of accelerometer samples around a keyframe (no gyro: keep it short)
  double gravity_max_force_error = 0.5;  // m/s^2: windows whose mean force is farther than this from 9.81 are
                                     // skipped (the camera was accelerating)

  void Describe(OptionVisitor& v);
  // Throws OptionError(field, message) for an unknown choice or a value out of range.
  void Check() const;
};

// The `gravity` edge that makes the graph hold R_i_j g_j = g_i (gravity directions seen in nodes i and
// j, unit, camera frames) for the current relative pose T_i_j: the measurement is T_i_j with its
// rotation tilted by the smallest rotation that satisfies the constraint, and the information is
// (I - g_j g_j^T) / sigma^2 on the rotation (in edge.h's right-perturbation frame, j's), zero elsewhere:
// rotations about g_j (yaw) and translation are not observed.
PoseGraphEdge BuildGravityEdge(int i, int j, const Eigen::Isometry3d& T_i_j, const Eigen::Vector3d& gravity_i,
                               const Eigen::Vector3d& gravity_j, double sigma_rad);

// What OptimisePoseGraph did.
struct OptimiserSummary {
  bool ok = false;            // false: the graph was unusable or Ceres failed; the poses are then unchanged
  std::string message;        // one line: termination, iterations, linear solver (and any fallback)
  double initial_cost = 0;    // Ceres cost 1/2 sum rho(|r|^2) of the final objective (loss at loss_scale,
                              // switches at 1) at the input poses
  double final_cost = 0;      // of the last solve at its end (prune mode: over the edges kept)
  int iterations = 0;         // Levenberg-Marquardt iterations, summed over all solves
  int solves = 0;             // number of Ceres solves (continuation, switches, prune rounds)
  double seconds = 0;         // wall time of the whole call
  std::vector<size_t> pruned_edges;  // indices into graph.edges, ascending: edges pruned (prune mode) or whose
                                     // switch ended below 0.5 (switchable mode)
  std::vector<double> edge_weights;  // per edge: 1 for non-loop edges; the switch (switchable), 0 or 1 (prune), 1
  std::vector<double> edge_chi2;     // per edge: r^T r at the final poses, unweighted by switches or loss
  std::string solver_report;         // Ceres's FullReport of the last solve (contains timings: keep it out of
                                     // anything hashed or compared)
};

// Optimises the node poses of `graph` in place, minimising sum rho(|r_e|^2) over the edges, r_e the
// residual of RelativePoseResidual and rho the loss on loop edges (identity on the others). Every
// `fixed` node is held constant; a connected component without one has its first node (in
// `graph->nodes` order) held constant instead, so the first node anchors an ordinary graph. Each pose
// is one 7-parameter block [x y z qx qy qz qw] on ceres::ProductManifold<EuclideanManifold<3>,
// EigenQuaternionManifold>; the linear solver is SPARSE_NORMAL_CHOLESKY on SuiteSparse (else Eigen's
// sparse Cholesky, said in `message`). The solves, in order:
//  1. graduated non-convexity (with a loss): from a drifted start correct loops have chi >> loss_scale,
//     where a redescending loss or a switch ignores them. Solve with the scale at the largest loop chi
//     and shrink it 8x per solve (Yang et al., "Graduated Non-Convexity for Robust Spatial Perception",
//     RA-L 2020), then solve at loss_scale: the result of mode none;
//  2. switchable: switches start at 1 / (1 + sigma^2 chi2) and are solved for with the poses;
//     prune: rounds of dropping loop edges with chi2 > prune_chi2 and re-solving (pruned edges stay
//     out), then one solve to function_tolerance.
// Intermediate solves stop at a relative cost change of 1e-3 (and the GNC ones above loss_scale after
// 5 iterations); the last solve runs to function_tolerance / max_iterations.
// Deterministic: the same graph and options give bit-identical poses and costs (one solver thread).
// Throws OptionError for invalid options; an invalid graph is reported in the summary (ok = false).
OptimiserSummary OptimisePoseGraph(const OptimiserOptions& options, PoseGraph* graph);

// The relative-pose residual of an edge (i, j), whitened:
//   r = sqrt_information * [R_meas^T (t_est - t_meas); 2 vec(q_meas^-1 q_est)],  T_est = T_i^-1 T_j,
// with sqrt_information^T sqrt_information = information and q_meas^-1 q_est taken with a non-negative
// scalar part. To first order this is the right perturbation delta with T_est = T_meas Exp(delta),
// the tangent that edge.h's Information6 refers to, so r^T r is the edge's chi2.
Eigen::Matrix<double, 6, 1> RelativePoseResidual(const Eigen::Isometry3d& world_from_i,
                                                 const Eigen::Isometry3d& world_from_j, const PoseGraphEdge& edge);

// d r / d (delta_i, delta_j) by Ceres's automatic differentiation through the pose manifold, with the
// tangent of a pose delta = (dp, dtheta) acting as p + dp and q <- [cos|dtheta|, sin|dtheta| dtheta /
// |dtheta|] * q (Ceres's EigenQuaternionManifold: a rotation by 2 dtheta about world axes). For tests.
Eigen::Matrix<double, 6, 12> RelativePoseJacobian(const Eigen::Isometry3d& world_from_i,
                                                  const Eigen::Isometry3d& world_from_j, const PoseGraphEdge& edge);

}  // namespace recon
