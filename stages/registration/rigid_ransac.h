// Robust rigid alignment of 3D-3D correspondences: RANSAC over 3-point samples with the pairwise
// distance pre-check (a rigid motion keeps distances, so a sample whose three distances
// differ between the frames is rejected before any fit), Umeyama fits (Eigen::umeyama), inliers by 3D
// distance and reprojection error, adaptive iteration count, and a refit on all inliers.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <cstdint>
#include <string>
#include <vector>

#include "pipeline/config/options.h"
#include "pipeline/core/depth_noise.h"
#include "pipeline/core/camera.h"
#include "pipeline/core/edge.h"

namespace recon {

struct RansacOptions {
  DepthNoise depth_noise;  // the session's depth noise model (set by the pipeline from the session; not an option)
  double confidence = 0.999;        // p in N = log(1 - p) / log(1 - w^3)
  int max_iterations = 1000;        // cap on samples drawn
  double precheck_tolerance = 0.02; // m, plus precheck_relative x distance: allowed change of a pairwise distance
  double precheck_relative = 0.03;
  double min_sample_spread = 0.05;  // m: samples with two points closer than this are rejected (degenerate)
  double inlier_distance = 0.02;    // m at 1 m depth; grows with the depth noise model (z^2)
  double inlier_reprojection = 3.0; // px, reprojection error into frame i
  int min_inliers = 15;             // fewer: the edge fails
  int refit_rounds = 2;             // refit on all inliers, recompute inliers, repeat

  void Describe(OptionVisitor& v);
  void Check() const;
};

// One 3D-3D correspondence: the same scene point seen in frame i and frame j.
struct Correspondence {
  Eigen::Vector3d p_i;   // in frame i's camera coordinates, m
  Eigen::Vector3d p_j;   // in frame j's camera coordinates, m
  Eigen::Vector2d uv_i;  // pixel in frame i (for the reprojection test)
  Eigen::Vector2d uv_j;  // pixel in frame j
};

struct RigidFit {
  bool ok = false;
  std::string reason;                  // why it failed
  Eigen::Isometry3d T_i_j = Eigen::Isometry3d::Identity();  // p_i ~ T_i_j * p_j
  std::vector<int> inliers;            // indices into the correspondences, increasing
  double rmse = 0;                     // m, of |p_i - T_i_j p_j| over the inliers
  Information6 information = Information6::Zero();  // see pipeline/core/edge.h for the convention
  int iterations = 0;                  // samples drawn
  int rejected_by_precheck = 0;        // samples rejected before fitting
};

// The rigidity pre-check: the three pairwise distances of sample (a0, a1, a2) in frame i agree with
// those of (b0, b1, b2) in frame j within tolerance + relative * distance.
bool PairwiseDistancesAgree(const Eigen::Vector3d a[3], const Eigen::Vector3d b[3], double tolerance, double relative);

// Information of T_i_j from point-to-point residuals r_k = T_i_j p_j,k - p_i,k at the inliers, each
// weighted by 1 / sigma_k^2 (sigma_k from the depths of both points): sum_k J_k^T J_k / sigma_k^2 with
// J_k = [R, -R [p_j,k]x] (edge.h's right perturbation).
Information6 PointToPointInformation(const std::vector<Correspondence>& c, const std::vector<int>& inliers,
                                     const Eigen::Isometry3d& T_i_j, const DepthNoise& noise);

// RANSAC + Umeyama. Fails (ok = false, with a reason) for fewer than 3 correspondences, when no sample
// passes the pre-check, or with fewer than min_inliers inliers; never throws for such data. The random
// generator is seeded with `seed` (the pair's cache key), so the result is reproducible.
RigidFit EstimateRigidRansac(const std::vector<Correspondence>& c, const Intrinsics& K, const RansacOptions& options,
                             uint64_t seed);

}  // namespace recon
