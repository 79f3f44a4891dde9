// Matching on real TUM pairs judged against the ground truth, shared by matching_test.cc (fr1/desk of
// sample_data) and matching_teddy_test.cc (fr3/teddy of ../shared, label shared): the claim
// that the predicted window keeps the true matches and drops the false ones.
#pragma once

#include <Eigen/Geometry>

#include <cstddef>
#include <filesystem>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "pipeline/core/camera.h"
#include "stages/features/orb_features.h"
#include "stages/registration/matching.h"

namespace recon::test {

constexpr double kInlierPx = 5.0;  // a match agrees with the ground truth within this, px at octave 0

// One colour + depth pair of a TUM folder.
struct TumPair {
  double t = 0;  // s, colour timestamp
  std::string rgb, depth;
};
// The rows of dir/associations.txt.
std::vector<TumPair> ReadAssociations(const std::filesystem::path& dir);
// rgb.txt's rows, each with the nearest row of depth.txt within 20 ms (TUM's associate.py default);
// rows without one are left out.
std::vector<TumPair> AssociateLists(const std::filesystem::path& dir);

// Features (default OrbOptions) and ground-truth pose (camera-to-world, interpolated at the colour
// timestamp) of a frame.
struct PosedFeatures {
  FrameFeatures features;
  Eigen::Isometry3d world_from_cam = Eigen::Isometry3d::Identity();
};
// Loads `pair` of `dir` (depth PNG / 5000); when `raw` has distortion the images are undistorted the
// way the decode stage does it (same camera matrix) and the features use raw.Undistorted(). Missing
// images or ground truth fail the test.
PosedFeatures LoadPosedFeatures(const std::filesystem::path& dir, const TumPair& pair, const Intrinsics& raw,
                                const std::vector<StampedPose>& gt);

// What one pair is held to.
struct PairLimits {
  size_t min_brute_matches = 200;    // brute-force matches
  size_t min_window_inliers = 200;   // window matches within the inlier bound of the reference pose
  double max_window_false = 0.02;    // fraction of the window's judged matches that are false
  double min_inliers_kept = 0.95;    // fraction of the brute-force inliers the window finds too
};

// Running totals over the pairs.
struct MatchTally {
  int brute_judged = 0, brute_false = 0, window_judged = 0, window_false = 0, raw_judged = 0, raw_false = 0;
};

// Matches a -> b by brute force and in the window predicted by the raw ground truth (radius 15 px, as
// an IMU prediction would be: a few px off), judges both against the corrected ground truth,
// checks the pair against `limits`, prints it and adds it to `tally`. K: of the features.
void CheckWindowOnPair(const PosedFeatures& fa, const PosedFeatures& fb, const Intrinsics& K, const std::string& label,
                       const PairLimits& limits, MatchTally* tally);
// Prints the false-match rates of `tally`.
void PrintTally(const std::string& tag, const MatchTally& tally);

}  // namespace recon::test
