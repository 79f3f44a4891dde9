// Keyframe bundle adjustment: camera poses and 3D landmarks refined together
// from the landmarks' observations (Triggs et al., "Bundle Adjustment - A
// Modern Synthesis", 1999). A pose graph only relates pairs of frames through
// their relative-pose estimates; here every keyframe that sees a point is tied
// to the same point, which is how feature-based SLAM (ORB-SLAM2, Mur-Artal &
// Tardos 2017) reaches millimetres. RGB-D observations carry the measured depth
// too, so scale is observed. Ceres stays inside bundle_adjustment.cc.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <cstddef>
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "pipeline/core/camera.h"
#include "pipeline/core/edge.h"

namespace recon {

// The matches between two keyframes: pairs (feature of keyframe a, feature of
// keyframe b).
struct KeyframeMatches {
  int a = -1, b = -1;  // keyframe indices
  std::vector<std::pair<int, int>> features;
};

// Landmark tracks: each a list of (keyframe, feature), at most one feature per
// keyframe.
struct Tracks {
  std::vector<std::vector<std::pair<int, int>>> tracks;  // tracks of two or more observations, in a
                                                         // deterministic order (by first observation)
  size_t refused = 0;                                    // matches not merged: they would have put two features of
                                                         // one keyframe in a track
};

// Union-find over the features of all keyframes: every match joins the two
// features' tracks, unless the joined track would hold two features of the same
// keyframe (an inconsistent track: one of its matches is wrong). Such a match
// is refused, which splits the track at it. Matches are taken in the given
// order, so the earlier pairs (the caller puts consecutive keyframes first) win
// a conflict. `feature_counts[k]` is the number of features of keyframe k.
Tracks BuildTracks(const std::vector<size_t>& feature_counts, const std::vector<KeyframeMatches>& matches);

// One observation of a landmark by a keyframe.
struct BaObservation {
  int keyframe = -1;
  int landmark = -1;
  Eigen::Vector2d pixel = Eigen::Vector2d::Zero();  // undistorted colour image, px
  double pixel_sigma = 1;                           // px (grows with the keypoint's pyramid level)
  double depth = 0;                                 // measured depth, m (0: none)
  double depth_sigma = 0;                           // m, of the measured depth
};

// A relative-pose measurement between two keyframes kept beside the landmarks
// (the pose graph's odometry and loop edges): it holds keyframes that see few
// landmarks to their neighbours.
struct BaPoseEdge {
  int a = -1, b = -1;                                       // keyframe indices
  Eigen::Isometry3d T_a_b = Eigen::Isometry3d::Identity();  // maps points of b into a
  Information6 information = Information6::Zero();          // edge.h's convention
};

struct BaProblem {
  Intrinsics K;
  std::vector<Eigen::Isometry3d> poses;    // world_from_cam per keyframe
  std::vector<Eigen::Vector3d> landmarks;  // world
  std::vector<BaObservation> observations;
  std::vector<uint8_t> inlier;    // per observation; 0 once rejected (SolveBundle
                                  // keeps it up to date)
  std::vector<BaPoseEdge> edges;  // relative-pose factors (none: a pure bundle adjustment)
};

struct BaSolveOptions {
  int rounds = 2;           // solves; between two, observations above the chi2 gate are removed
  int max_iterations = 30;  // Levenberg-Marquardt iterations per solve
  double chi2_2 = 5.991;    // gate of a pixel-only observation (chi2, 2 dof, p = 0.05)
  double chi2_3 = 7.815;    // gate of a pixel + depth observation (chi2, 3 dof, p = 0.05)
  bool depth = true;        // use the depth residual of observations that have one
};

struct BaReport {
  bool ok = false;
  std::string message;            // Ceres's termination, iterations, linear solver
  size_t poses = 0;               // optimised (not fixed) poses
  size_t landmarks = 0;           // landmarks in the problem
  size_t observations = 0;        // observations used in the last solve
  size_t outliers = 0;            // observations removed by the chi2 gate in this call
  double rms_before_px = 0;       // reprojection RMS over the observations kept at the end, at the input
  double rms_after_px = 0;        // and at the output
  double depth_rms_before_m = 0;  // depth residual RMS over the kept observations with depth
  double depth_rms_after_m = 0;
  int iterations = 0;
};

// Minimises sum rho(|r|^2) over the inlier observations of the landmarks with
// `landmark_active` set, r = [(project(T_c_w X) - pixel) / pixel_sigma; (z_c -
// depth) / depth_sigma] (the depth part only for observations with depth), rho
// Huber at the gate's chi, plus the edges' whitened relative-pose residuals
// (optimiser.h RelativePoseResidual; no loss) for every edge touching a free
// pose. Poses with `pose_free` unset and not observed are left out; observed
// ones are held constant (the gauge: at least one pose must be held, the caller
// holds the first keyframe). Between rounds, observations whose chi2 exceeds
// the gate are marked as outliers, and landmarks left with fewer than two
// inlier observations are dropped from the next solve. SPARSE_SCHUR (landmarks
// eliminated first) on SuiteSparse when available. Deterministic (one thread).
BaReport SolveBundle(const BaSolveOptions& options, const std::vector<uint8_t>& pose_free,
                     const std::vector<uint8_t>& landmark_active, BaProblem* problem);

// The whitened residual's chi2 of one observation at the problem's current
// state (depth part included when `depth` and the observation has one), and the
// plain pixel error (px); for tests and reports. The chi2 of a pose edge at the
// problem's poses, with `information` (the edge's own when null).
double PoseEdgeChi2(const BaProblem& problem, const BaPoseEdge& edge, const Information6* information = nullptr);

double ObservationChi2(const BaProblem& problem, const BaObservation& o, bool depth, double* pixel_error = nullptr);

}  // namespace recon
