// The fr3/teddy frames the benchmarks run on (../shared/data), loaded once per use: rows first,
// first + step, ... of associations.txt, colour PNG and depth PNG / 5000, with the ground-truth pose
// interpolated at the colour timestamp.
#pragma once

#include <Eigen/Geometry>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "pipeline/core/camera.h"
#include "pipeline/core/trajectory_io.h"
#include "pipeline/eval/interpolate.h"
#include "tests/support/test_support.h"

namespace recon::bench {

inline Intrinsics TeddyIntrinsics() {
  Intrinsics K;
  K.fx = 535.4, K.fy = 539.2, K.cx = 320.1, K.cy = 247.6;
  return K;
}

struct TeddyFrame {
  double t = 0;                                                        // s, colour timestamp
  cv::Mat bgr;                                                         // CV_8UC3
  cv::Mat depth;                                                       // CV_32FC1, m
  Eigen::Isometry3d world_from_cam = Eigen::Isometry3d::Identity();  // ground truth (when with_pose)
};

// Up to `count` frames. With `with_pose`, rows without a ground-truth pose are skipped; without it,
// every row counts and a missing row gives no frames at all. Empty when the data is missing.
inline std::vector<TeddyFrame> LoadTeddy(int count, int first, int step, bool with_pose) {
  const auto dir = test::SharedDataDir() / "rgbd_dataset_freiburg3_teddy_200frames";
  std::ifstream list(dir / "associations.txt");
  if (!list) return {};
  const std::vector<StampedPose> gt = with_pose ? ReadTumTrajectory(dir / "groundtruth.txt") : std::vector<StampedPose>{};
  std::vector<std::string> lines;
  for (std::string line; std::getline(list, line);)
    if (!line.empty() && line[0] != '#') lines.push_back(line);
  std::vector<TeddyFrame> frames;
  for (int row = first; static_cast<int>(frames.size()) < count; row += step) {
    if (row >= static_cast<int>(lines.size())) return with_pose ? frames : std::vector<TeddyFrame>{};
    std::istringstream fields(lines[static_cast<size_t>(row)]);
    TeddyFrame f;
    double t_depth = 0;
    std::string rgb, depth;
    fields >> f.t >> rgb >> t_depth >> depth;
    if (with_pose) {
      const auto pose = InterpolatePose(gt, f.t, 0.1);
      if (!pose) continue;
      f.world_from_cam = *pose;
    }
    f.bgr = cv::imread((dir / rgb).string(), cv::IMREAD_COLOR);
    cv::imread((dir / depth).string(), cv::IMREAD_UNCHANGED).convertTo(f.depth, CV_32F, 1.0 / 5000);
    if (f.bgr.empty() || f.depth.empty()) return {};
    frames.push_back(std::move(f));
  }
  return frames;
}

}  // namespace recon::bench
