// ORB features of one frame (oFAST on an image pyramid + rBRIEF, Rublee et al. 2011),
// spread over the image by grid bucketing and back-projected to 3D with the filtered depth.
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "pipeline/config/options.h"
#include "pipeline/core/camera.h"

namespace recon {

// Options of ORB extraction (YAML section "features", 2D part).
struct OrbOptions {
  int max_features = 1000;     // keypoints per frame
  int levels = 8;              // pyramid levels
  double scale_factor = 1.2;   // pyramid scale between levels
  int fast_threshold = 20;     // FAST threshold (intensity units)
  int edge_threshold = 19;     // border without keypoints, px (ORB-SLAM's value; >= patch radius)
  int grid_cols = 8;           // bucketing grid: keypoints are spread over grid_cols x grid_rows cells
  int grid_rows = 6;
  double min_depth = 0.1;      // m: a keypoint's depth outside [min_depth, max_depth] counts as missing
  double max_depth = 10.0;     // m

  void Describe(OptionVisitor& v);
  void Check() const;  // throws OptionError(field, message)
};

// One keypoint, in pixels of the (undistorted) colour image.
struct Keypoint {
  float x = 0, y = 0;      // px
  float size = 0;          // diameter of the meaningful neighbourhood, px
  float angle = 0;         // orientation, degrees
  float response = 0;      // detector response
  int32_t octave = 0;      // pyramid level it was found on
};

// The features of one frame. Index k refers to the same feature in every vector / descriptor row.
struct FrameFeatures {
  int width = 0, height = 0;                 // image size, px
  std::vector<Keypoint> keypoints;
  cv::Mat descriptors;                       // N x 32, CV_8UC1 (256-bit rBRIEF)
  std::vector<Eigen::Vector3f> points;       // camera-frame 3D point (m); zero where !has_depth[k]
  std::vector<uint8_t> has_depth;            // 1 when the keypoint's depth was valid

  size_t size() const { return keypoints.size(); }
  size_t WithDepth() const;
};

// Extracts ORB features from a BGR image and back-projects them with `depth_m` (CV_32FC1, metres,
// 0 = invalid) through `K` (an undistorted pinhole). Keypoints without valid depth are kept (for 2D
// use) and flagged. Deterministic.
FrameFeatures ExtractOrb(const cv::Mat& bgr, const cv::Mat& depth_m, const Intrinsics& K, const OrbOptions& options);

// Versioned binary blob ("RORB" magic, version) of a FrameFeatures, for the cache.
std::string EncodeFeatures(const FrameFeatures& f);
// Inverse of EncodeFeatures; false (with a reason) for bytes that are not such a blob.
bool DecodeFeatures(std::string_view bytes, FrameFeatures* f, std::string* error);

}  // namespace recon
