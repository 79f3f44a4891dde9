// ORB features of one frame (oFAST on an image pyramid + rBRIEF, Rublee et al. 2011),
// spread over the image by grid bucketing and back-projected to 3D with the filtered depth.
#pragma once

#include <opencv2/core.hpp>

#include "pipeline/config/options.h"
#include "pipeline/core/camera.h"
#include "pipeline/core/features_blob.h"  // FrameFeatures, Keypoint and the cache blob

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

// Extracts ORB features from a BGR image and back-projects them with `depth_m` (CV_32FC1, metres,
// 0 = invalid) through `K` (an undistorted pinhole). Keypoints without valid depth are kept (for 2D
// use) and flagged. Deterministic.
FrameFeatures ExtractOrb(const cv::Mat& bgr, const cv::Mat& depth_m, const Intrinsics& K, const OrbOptions& options);

}  // namespace recon
