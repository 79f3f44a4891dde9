#include "tests/features/features_test_frames.h"

#include <gtest/gtest.h>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <fstream>
#include <sstream>

#include "stages/decode/sensor_presets.h"
#include "tests/support/test_support.h"

namespace recon::test {

Intrinsics TumFr1() { return FindSensorPreset("tum_fr1")->intrinsics; }

Intrinsics TumFr3() { return FindSensorPreset("tum_fr3")->intrinsics; }

std::filesystem::path DeskDir() { return SampleDataDir() / "rgbd_dataset_freiburg1_desk_9frames"; }
std::filesystem::path CabinetDir() { return SampleDataDir() / "rgbd_dataset_freiburg3_cabinet_keyframes"; }
std::filesystem::path TeddyDir() { return SharedDataDir() / "rgbd_dataset_freiburg3_teddy_200frames"; }

RgbdFrame LoadTumFrame(const std::filesystem::path& dir, int row, const Intrinsics& raw) {
  std::ifstream list(dir / "associations.txt");
  std::string line;
  for (int k = 0; std::getline(list, line);) {
    if (line.empty() || line[0] == '#' || k++ != row) continue;
    std::istringstream fields(line);
    double t_depth = 0;
    std::string rgb, depth;
    RgbdFrame f;
    fields >> f.t >> rgb >> t_depth >> depth;
    f.bgr = cv::imread((dir / rgb).string(), cv::IMREAD_COLOR);
    const cv::Mat depth_raw = cv::imread((dir / depth).string(), cv::IMREAD_UNCHANGED);
    if (f.bgr.empty() || depth_raw.type() != CV_16UC1 || depth_raw.size() != f.bgr.size()) {
      ADD_FAILURE() << "cannot read " << rgb << " / " << depth << " under " << dir;
      return {};
    }
    depth_raw.convertTo(f.depth, CV_32F, 1.0 / 5000);
    if (raw.HasDistortion()) {
      const cv::Matx33d camera(raw.fx, 0, raw.cx, 0, raw.fy, raw.cy, 0, 0, 1);
      cv::Mat map_x, map_y;
      cv::initUndistortRectifyMap(camera, cv::Mat(raw.dist), cv::Mat(), camera, f.bgr.size(), CV_32FC1, map_x, map_y);
      cv::Mat bgr, depth_m;
      cv::remap(f.bgr, bgr, map_x, map_y, cv::INTER_LINEAR, cv::BORDER_CONSTANT);
      cv::remap(f.depth, depth_m, map_x, map_y, cv::INTER_NEAREST, cv::BORDER_CONSTANT);
      f.bgr = bgr, f.depth = depth_m;
    }
    return f;
  }
  ADD_FAILURE() << "no row " << row << " in " << (dir / "associations.txt");
  return {};
}

}  // namespace recon::test
