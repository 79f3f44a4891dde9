// Binary descriptor matching between two frames: brute force, or within a window around the
// position a predicted relative pose gives each feature (few candidates, so few false matches).
#pragma once

#include <Eigen/Geometry>

#include <vector>

#include "pipeline/config/options.h"
#include "pipeline/core/camera.h"
#include "stages/features/orb_features.h"

namespace recon {

struct MatchOptions {
  int max_distance = 64;        // Hamming distance accepted, bits (never above 128)
  double ratio = 0.8;           // best / second-best distance must be below this (1 = no ratio test)
  bool mutual = true;           // keep only mutual best matches
  double window_radius = 15;    // px, predicted-window search radius
  int min_matches = 40;         // fewer matches in the window: widen the radius x2, then fall back to brute force

  void Describe(OptionVisitor& v);
  void Check() const;
};

// A match between feature `a` of the first frame and feature `b` of the second.
struct Match {
  int a = -1;
  int b = -1;
  int distance = 0;  // Hamming, bits
};

// Hamming distance of two 32-byte descriptors.
int HammingDistance(const uint8_t* x, const uint8_t* y);

// Every feature of `a` against every feature of `b`; distance threshold, ratio test and mutual check
// as in `options`. Matches sorted by `a`. Deterministic (ties go to the lower index).
std::vector<Match> MatchBruteForce(const FrameFeatures& a, const FrameFeatures& b, const MatchOptions& options);

// Predicted-window matching: each feature of `a` with depth is moved by `b_from_a` (maps points of
// frame a into frame b), projected with `K`, and matched only against features of `b` within
// `radius` px of the projection (found through a spatial grid). The ratio test is taken within the
// window; the mutual check considers, for each feature of `b`, the features of `a` whose projections
// fall within `radius` of it. Features of `a` without depth are not matched. Sorted by `a`.
std::vector<Match> MatchInWindow(const FrameFeatures& a, const FrameFeatures& b, const Eigen::Isometry3d& b_from_a,
                                 const Intrinsics& K, double radius, const MatchOptions& options);

}  // namespace recon
