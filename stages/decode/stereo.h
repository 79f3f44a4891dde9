// Stereo sessions: the rig (two calibrated cameras, rectified with OpenCV), depth from a rectified
// pair (semi-global matching or sparse ORB matching along the rows) and the stereo depth noise model.
//
// The depth a stereo pair gives is z = f b / d for a disparity d (px) of a rectified pair with focal
// length f (px) and baseline b (m). A disparity error of sigma_d px makes a depth error of
//   sigma_z = z^2 sigma_d / (f b)
// (first-order propagation of z = f b / d; e.g. Gallup, Frahm, Mordohai & Pollefeys, CVPR 2008).
#pragma once

#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include <string>

#include "pipeline/config/options.h"
#include "pipeline/core/camera.h"

namespace recon {

// Options of stereo depth (YAML section "stereo"); used by decode for stereo sessions only.
struct StereoOptions {
  std::string method = "sgbm";   // sgbm (dense semi-global matching) | sparse (ORB matches along the rows)
  double min_depth = 0.3;        // m: the nearest depth searched; sets the disparity range, f b / min_depth
  int block_size = 5;            // px, odd: SGBM's matching block
  int uniqueness = 10;           // %: the best cost must beat the second best by this margin
  int lr_max_diff = 1;           // px: left-right consistency check (-1 = off)
  int speckle_window = 100;      // px: disparity blobs smaller than this are removed as speckle (0 = off)
  int speckle_range = 2;         // px: disparity variation within one blob
  double disparity_sigma = 0.25; // px: the disparity noise of the depth noise model
  bool refine_corners = true;    // sgbm: ORB corners take the sparse matcher's disparity (see stereo.cc)
  int sparse_features = 2000;    // sparse: ORB keypoints per image
  int sparse_radius = 2;         // sparse: px, each matched keypoint's depth covers this radius

  void Describe(OptionVisitor& v);
  void Check() const;
};

// A calibrated pair and its rectification.
struct StereoRig {
  Intrinsics left, right;                                            // as recorded (with distortion)
  Eigen::Isometry3d right_from_left = Eigen::Isometry3d::Identity();  // p_right = right_from_left * p_left
  // Rectified (what decode outputs): the left camera rotated by rect_from_left about its centre.
  Intrinsics rectified;                                               // distortion-free, same size as left
  double baseline = 0;                                                // m
  Eigen::Matrix3d rect_from_left = Eigen::Matrix3d::Identity();
  bool needs_remap = true;   // false: the pair is rectified already (no distortion, parallel, same camera)
  cv::Mat map_lx, map_ly, map_rx, map_ry;  // rectification maps (CV_32FC1), when needs_remap

  // The noise model's sigma_z at depth z, m.
  double DepthSigma(double z, double disparity_sigma) const;
  // "left ...|right ...|right_from_left ..." with every number: for cache keys.
  std::string KeyText() const;
};

// Rectifies the pair with OpenCV's stereoRectify (Bouguet's method; zero disparity at infinity, only
// valid pixels kept). Throws InputError (naming `source`) when the cameras differ in size, the
// baseline is not positive or is not mostly along the left camera's x axis (a vertical rig).
StereoRig MakeStereoRig(const Intrinsics& left, const Intrinsics& right, const Eigen::Isometry3d& right_from_left,
                        const std::string& source);

// Depth of the left rectified image from a pair as recorded (BGR or grey, 8-bit).
struct StereoFrame {
  cv::Mat colour;      // CV_8UC3, the left image rectified
  cv::Mat depth;       // CV_32FC1, m, 0 = no depth
  cv::Mat confidence;  // CV_8UC1, 0 = no depth, 255 = the disparity agrees with all 8 neighbours (within 1 px)
};
StereoFrame ComputeStereoDepth(const StereoRig& rig, const StereoOptions& options, const cv::Mat& left,
                               const cv::Mat& right);

// The disparity range SGBM searches for this rig: f b / min_depth rounded up to a multiple of 16,
// at most the image width less the block.
int StereoDisparities(const StereoRig& rig, const StereoOptions& options);

}  // namespace recon
