// Pairwise consistency of loop closures (PCM: Mangelson, Dominic, Eustice & Vasudevan, "Pairwise
// Consistent Measurement Set Maximization for Robust Multi-robot Map Merging", ICRA 2018). Two loops
// (a, b) and (c, d) close a cycle with the odometry, a -> b -> d -> c -> a:
//   E = T_a_b * odo(b -> d) * T_c_d^-1 * odo(c -> a),
// which is the identity when both loops and the odometry are right. Its squared Mahalanobis distance
// under the covariance of the two loops and of the odometry steps the cycle runs over is chi-square
// with 6 degrees of freedom; the loops kept are the largest set whose every pair is below a quantile
// of it (a maximum clique of the consistency graph, found greedily).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstddef>
#include <vector>

#include "pipeline/core/edge.h"

namespace recon {

using Covariance6 = Eigen::Matrix<double, 6, 6>;

// The odometry's uncertainty as a random walk: step k (trajectory index k-1 -> k) has covariance
// Sigma_k in its own right-perturbation tangent (edge.h's convention), which moves every later pose
// by the world-frame perturbation w_k = Ad(P_k) delta_k, covariance W_k = Ad(P_k) Sigma_k Ad(P_k)^T.
// Sums of W_k over any range of steps come from a segment tree (additions only: no difference of two
// large prefix sums, which would cancel badly next to a broken step's huge variance).
class OdometryCovariance {
 public:
  // `poses`: world_from_cam per trajectory index; `step_information[k]`: the information of step k
  // (index 0 is not a step and is ignored). A zero information gives a huge but finite variance.
  OdometryCovariance(std::vector<Eigen::Isometry3d> poses, const std::vector<Information6>& step_information);

  size_t size() const { return poses_.size(); }
  const Eigen::Isometry3d& pose(size_t k) const { return poses_[k]; }
  // Sum of W_k over the steps k in (from, to], from <= to.
  Covariance6 WorldSum(size_t from, size_t to) const;
  // The covariance of odo(from -> to) = P_from^-1 P_to in its right-perturbation tangent, from < to.
  Covariance6 RelativeCovariance(size_t from, size_t to) const;

 private:
  std::vector<Eigen::Isometry3d> poses_;
  size_t leaves_ = 1;              // a power of two >= size()
  std::vector<Covariance6> tree_;  // node n covers leaves [.., ..]; leaf k at leaves_ + k
};

// A loop between two trajectory positions: T_a_b maps points of b into a.
struct LoopMeasurement {
  size_t a = 0, b = 0;
  Eigen::Isometry3d T_a_b = Eigen::Isometry3d::Identity();
  Information6 information = Information6::Zero();
};

// The cycle error of two loops and its squared Mahalanobis distance.
struct CycleCheck {
  Eigen::Matrix<double, 6, 1> error = Eigen::Matrix<double, 6, 1>::Zero();  // (translation m, rotation rad)
  double mahalanobis2 = 0;
};
CycleCheck CheckCycle(const LoopMeasurement& x, const LoopMeasurement& y, const OdometryCovariance& odometry);

// One loop against the odometry alone, the cycle E = T_a_b^-1 * odo(a -> b), under the covariance of
// the loop and of the odometry steps between a and b.
CycleCheck CheckAgainstOdometry(const LoopMeasurement& x, const OdometryCovariance& odometry);

// The p-quantile of the chi-square distribution with 6 degrees of freedom (p in (0, 1)).
double ChiSquare6Quantile(double p);

// The largest set of mutually consistent loops: `consistent[i][j]` (symmetric) says whether loops i
// and j may both be right, `cost[i][j]` their cycle's squared Mahalanobis distance. Greedy: from each
// loop, add the consistent loop with the most consistent neighbours among those left until none is
// left; the largest such clique wins, then the one with the smallest total cost, then the one whose
// sorted members come first. Returns sorted indices.
std::vector<size_t> LargestConsistentSet(const std::vector<std::vector<char>>& consistent,
                                         const std::vector<std::vector<double>>& cost);

}  // namespace recon
