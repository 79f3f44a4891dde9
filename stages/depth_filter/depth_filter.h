// Invalid-aware median filtering of depth with salt-and-pepper peak removal: isolated pixels far from
// every valid neighbour are removed first, then each pixel takes the median of its valid neighbours.
#pragma once

#include <opencv2/core.hpp>

#include <string>

#include "pipeline/config/options.h"

namespace recon {

// Options of the depth_filter stage (YAML section `depth_filter`).
struct DepthFilterOptions {
  bool enabled = true;          // false: the stage passes decoded depth through untouched
  int kernel = 5;               // side of the square window, px (odd, 3..15)
  double peak_threshold = 0.05; // a pixel deviating from its window median by more than this fraction of the
                                // median is a peak candidate (5%: ~4 Kinect v1 quantisation steps at 4 m)
  std::string peak_action = "replace";  // "replace": peak := median of its valid neighbours; "invalidate": := 0
  std::string mode = "peaks";   // "peaks": only peaks change; "median": every valid pixel := its window median
  int surface_support = 3;      // a candidate with at least this many valid neighbours within peak_threshold of
                                // its own depth lies on a surface, so it is kept: a corner has ((k+1)/2)^2 - 1
                                // such neighbours, a 1 px line k - 1 (use 2 with kernel 3 to keep lines);
                                // an isolated outlier has none. 0: no guard (every candidate is a peak)
  double min_depth = 0.1;       // m; valid depth range, values outside it become invalid
  double max_depth = 10.0;      // m
  double min_valid_fraction = 0.3;  // a valid pixel is judged only when at least this fraction of its window
                                    // (centre included) is valid; otherwise it is kept as it is
  bool fill_holes = false;      // fill isolated invalid pixels with the median of their neighbours. Off by
                                // default: it invents measurements, and a missing pixel costs downstream stages
                                // (features, ICP, TSDF fusion over many frames) far less than a wrong one
  double fill_min_valid = 0.75; // fill only when at least this fraction of the window is valid AND within
                                // peak_threshold of the median (so holes at depth discontinuities stay holes)

  void Describe(OptionVisitor& v);
  // Throws OptionError(field, message): kernel odd and in 3..15, min_depth < max_depth, known choices, ranges.
  void Check() const;
};

// What FilterDepth did to one frame, in pixels.
struct DepthFilterStats {
  int valid_in = 0;           // input pixels valid and within [min_depth, max_depth]
  int valid_out = 0;          // output pixels > 0
  int peaks_replaced = 0;     // peaks set to their neighbours' median
  int peaks_invalidated = 0;  // peaks set to 0
  int holes_filled = 0;       // invalid pixels filled (fill_holes)
  int out_of_range = 0;       // input pixels > 0 but outside [min_depth, max_depth] (set to 0)
};

// Filters a depth image (CV_32FC1, metres; 0, negative or NaN = invalid). Returns CV_32FC1
// metres with invalid = 0, the same size. Invalid pixels never enter a median, so they cannot spread.
// With `enabled` false only invalid values are set to 0. Deterministic and independent of the
// number of threads (rows run in parallel with TBB). `stats` may be null. Throws
// std::invalid_argument for another image type and OptionError for invalid options.
cv::Mat FilterDepth(const cv::Mat& depth_m, const DepthFilterOptions& options, DepthFilterStats* stats);

}  // namespace recon
