// Real RGB-D frames for the feature tests. The repository's sample_data (fr1/desk, fr3/cabinet) may be
// read by any test; ../shared (fr3/teddy) only by the executables registered with
// recon_add_shared_test (a clone on its own has no ../shared).
#pragma once

#include <opencv2/core.hpp>

#include <filesystem>
#include <string>

#include "pipeline/core/camera.h"

namespace recon::test {

// TUM fr1 (Kinect; the colour images are distorted) and fr3 (images already undistorted), from the
// TUM calibration page as in stages/decode/sensor_presets.cc.
Intrinsics TumFr1();
Intrinsics TumFr3();

std::filesystem::path DeskDir();     // sample_data: fr1/desk, 9 frames (associations.txt: rows 0-1)
std::filesystem::path CabinetDir();  // sample_data: fr3/cabinet, 58 keyframes, JPEG colour
std::filesystem::path TeddyDir();    // ../shared: fr3/teddy, 200 frames (shared executables only)

struct RgbdFrame {
  double t = 0;   // s, colour timestamp
  cv::Mat bgr;    // CV_8UC3
  cv::Mat depth;  // CV_32FC1, m, 0 = invalid
};

// Row `row` (0-based, comments skipped) of dir/associations.txt: the colour image and the 16-bit
// depth / 5000. When `raw` has distortion both are undistorted the way the decode stage does it
// (same camera matrix; colour bilinear, depth nearest), so they fit raw.Undistorted(). A missing row
// or image fails the test and gives empty images.
RgbdFrame LoadTumFrame(const std::filesystem::path& dir, int row, const Intrinsics& raw);

// A real frame named for parameterised tests.
struct FrameSource {
  std::string name;  // a test name suffix: letters, digits, underscores
  std::filesystem::path dir;
  int row = 0;
  Intrinsics raw;  // of the images on disk

  RgbdFrame Load() const { return LoadTumFrame(dir, row, raw); }
  Intrinsics K() const { return raw.Undistorted(); }  // of the loaded images
};

inline FrameSource DeskFrame(int row) { return {"desk" + std::to_string(row), DeskDir(), row, TumFr1()}; }
inline FrameSource CabinetFrame(int row) { return {"cabinet" + std::to_string(row), CabinetDir(), row, TumFr3()}; }
inline FrameSource TeddyFrame(int row) { return {"teddy" + std::to_string(row), TeddyDir(), row, TumFr3()}; }

}  // namespace recon::test
