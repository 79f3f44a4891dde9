// Which verified loop candidates become loop edges, and why the others do not. A loop bends the whole
// pose graph, so it must not be wrong quietly: a candidate is accepted only when its 2D and 3D
// estimates agree, or when the one estimate it has passes a strict test; it must then agree with the
// odometry (within the drift bound, and within the odometry's own covariance) and be pairwise
// consistent with the other loops (loop_consistency.h). Every rejection carries its reason and its
// figures (loops.json). These rules run on the cached verifications: changing their options
// recomputes nothing.
#pragma once

#include <Eigen/Core>
#include <functional>
#include <string>
#include <vector>

#include "pipeline/config/options.h"
#include "pipeline/core/depth_noise.h"
#include "pipeline/core/edge.h"
#include "stages/features/cloud_features.h"
#include "stages/registration/icp.h"

namespace recon {

// Options of loop acceptance (YAML section "loop_acceptance").
struct LoopAcceptanceOptions {
  int strict_2d_min_inliers = 60;  // a 2D-only loop needs this many RANSAC inliers (1.5x loop_closure.min_inliers)
  double strict_2d_min_inlier_ratio = 0.6;  // and this fraction of its correspondences as inliers
  double strict_3d_min_fitness = 0.7;       // a 3D-only loop needs this ICP fitness (fraction of source points)
  double strict_3d_max_rmse_ratio = 1.25;   // and an inlier RMSE at most this multiple of the noise model's (1)
  bool consistency = true;                  // each loop vs the odometry's covariance, then the largest pairwise
                                            // consistent set of loops (PCM)
  double consistency_confidence = 0.999;    // consistent below this chi-square(6) quantile (probability)

  void Describe(OptionVisitor& v);
  void Check() const;
};

// Why a candidate was rejected, as counted in run.json's loop_closure summary.
inline constexpr const char* kRejectVerification = "verification_failed";
inline constexpr const char* kRejectDisagree = "2d_3d_disagree";
inline constexpr const char* kRejectStrict2d = "strict_2d";
inline constexpr const char* kRejectStrict3d = "strict_3d";
inline constexpr const char* kRejectDrift = "drift_bound";
inline constexpr const char* kRejectOdometry = "inconsistent_with_odometry";
inline constexpr const char* kRejectInconsistent = "inconsistent_with_loops";

// The rules a loop is accepted by.
inline constexpr const char* kRuleAgree = "2d_3d_agree";
inline constexpr const char* kRuleStrict2d = "strict_2d";
inline constexpr const char* kRuleStrict3d = "strict_3d";

// What decided one candidate.
struct LoopVerdict {
  bool accepted = false;
  std::string rule;    // accepted: kRuleAgree | kRuleStrict2d | kRuleStrict3d
  std::string kind;    // rejected: one of the kReject* names
  std::string reason;  // rejected: why, with the figures
};

// The RMS nearest-neighbour distance between two voxel samplings (leaf `voxel`, m) of one surface,
// correctly aligned: the in-plane offset between the two lattices (a point uniform in a square cell of
// side v lies v / sqrt(6) RMS from its corner) and the axial noise of both clouds' points, `sigma_i`
// and `sigma_j` (m, RMS over the points of the noise model, DepthSigmaRms).
double ExpectedAlignedRmse(double voxel, double sigma_i, double sigma_j);

// The RMS over a cloud's points of the Kinect depth noise at their depths (Nguyen, Izadi & Lovell
// 2012, KinectDepthSigma), m; 0 for an empty cloud.
double DepthSigmaRms(const std::vector<Eigen::Vector3f>& points_in_camera, const DepthNoise& noise);

// ExpectedAlignedRmse of two keyframe clouds as ICP measures it: at its finest level, whose points are
// the clouds' own when they are coarser, with each cloud's noise from `icp.depth_noise`.
double ExpectedIcpRmse(const CloudFeatures& ci, const CloudFeatures& cj, const IcpOptions& icp);

// The first test of a verified candidate, on its cached verification edge: agreeing 2D and 3D
// estimates are accepted; disagreeing ones are rejected; a single estimate must pass the strict test
// of its kind. `expected_rmse_3d` gives ExpectedAlignedRmse for the pair's clouds; it is called only
// for a 3D-only candidate.
LoopVerdict JudgeVerification(const Edge& verified, const LoopAcceptanceOptions& options,
                              const std::function<double()>& expected_rmse_3d);

}  // namespace recon
