#include "tests/features/orb_frame_checks.h"

#include <opencv2/core/utility.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

namespace recon::test {

bool SameFeatures(const FrameFeatures& x, const FrameFeatures& y) {
  if (x.width != y.width || x.height != y.height || x.size() != y.size()) return false;
  for (size_t k = 0; k < x.size(); ++k) {
    const Keypoint &p = x.keypoints[k], &q = y.keypoints[k];
    if (p.x != q.x || p.y != q.y || p.size != q.size || p.angle != q.angle || p.response != q.response ||
        p.octave != q.octave || x.points[k] != y.points[k] || x.has_depth[k] != y.has_depth[k])
      return false;
  }
  return x.descriptors.size() == y.descriptors.size() && x.descriptors.type() == y.descriptors.type() &&
         (x.size() == 0 || cv::countNonZero(x.descriptors != y.descriptors) == 0);
}

void OrbFrameTest::SetUp() {
  frame_ = GetParam().frame.Load();
  ASSERT_FALSE(frame_.bgr.empty());
  ASSERT_EQ(frame_.depth.size(), frame_.bgr.size());
  K_ = GetParam().frame.K();
  features_ = ExtractOrb(frame_.bgr, frame_.depth, K_, options_);
}

TEST_P(OrbFrameTest, ManyKeypointsWith32ByteDescriptors) {
  EXPECT_GE(features_.size(), GetParam().min_features);
  EXPECT_LE(features_.size(), static_cast<size_t>(options_.max_features));
  EXPECT_EQ(features_.width, 640);
  EXPECT_EQ(features_.height, 480);
  EXPECT_EQ(features_.descriptors.rows, static_cast<int>(features_.size()));
  EXPECT_EQ(features_.descriptors.cols, 32);
  EXPECT_EQ(features_.descriptors.type(), CV_8UC1);
  EXPECT_EQ(features_.points.size(), features_.size());
  EXPECT_EQ(features_.has_depth.size(), features_.size());
  for (const Keypoint& k : features_.keypoints) {
    EXPECT_TRUE(k.x >= 0 && k.x < 640 && k.y >= 0 && k.y < 480);
    EXPECT_TRUE(k.octave >= 0 && k.octave < options_.levels);
  }
}

// Every grid cell where FAST finds corners at level 0 gets keypoints, and none holds more than
// 3x its share of the budget.
TEST_P(OrbFrameTest, KeypointsSpreadOverTheGrid) {
  const int cols = options_.grid_cols, rows = options_.grid_rows;
  const double quota = static_cast<double>(options_.max_features) / (cols * rows);
  std::vector<int> count(cols * rows, 0), corners(cols * rows, 0);
  auto cell_of = [&](float x, float y) {
    return std::min(rows - 1, static_cast<int>(y / (480.0 / rows))) * cols +
           std::min(cols - 1, static_cast<int>(x / (640.0 / cols)));
  };
  for (const Keypoint& k : features_.keypoints) ++count[cell_of(k.x, k.y)];
  cv::Mat grey;
  cv::cvtColor(frame_.bgr, grey, cv::COLOR_BGR2GRAY);
  std::vector<cv::KeyPoint> fast;
  cv::FAST(grey, fast, options_.fast_threshold, true);
  const float border = static_cast<float>(options_.edge_threshold);
  for (const cv::KeyPoint& k : fast)
    if (k.pt.x >= border && k.pt.y >= border && k.pt.x < 640 - border && k.pt.y < 480 - border)
      ++corners[cell_of(k.pt.x, k.pt.y)];
  int textured = 0;
  for (int c = 0; c < cols * rows; ++c) {
    if (corners[c] >= 3) {
      ++textured;
      EXPECT_GT(count[c], 0) << "cell " << c << " has " << corners[c] << " FAST corners but no keypoint";
    }
    EXPECT_LE(count[c], 3 * quota) << "cell " << c;
  }
  std::printf("%s: %zu keypoints, %d of %d cells textured\n", GetParam().frame.name.c_str(), features_.size(),
              textured, cols * rows);
  EXPECT_GE(textured, GetParam().min_textured_cells);  // textured enough for the check to mean something
}

TEST_P(OrbFrameTest, DepthFlagsFollowTheDepthImage) {
  size_t with_depth = 0;
  for (size_t k = 0; k < features_.size(); ++k) {
    const Keypoint& kp = features_.keypoints[k];
    const float z = frame_.depth.at<float>(static_cast<int>(std::lround(kp.y)), static_cast<int>(std::lround(kp.x)));
    const bool valid = z >= options_.min_depth && z <= options_.max_depth;
    ASSERT_EQ(features_.has_depth[k], valid ? 1 : 0) << k;
    if (!valid) {
      EXPECT_EQ(features_.points[k], Eigen::Vector3f::Zero());
      continue;
    }
    ++with_depth;
    EXPECT_FLOAT_EQ(features_.points[k].z(), z);
    const Eigen::Vector2d uv = K_.Project(features_.points[k].cast<double>());
    EXPECT_LT((uv - Eigen::Vector2d(kp.x, kp.y)).norm(), 0.5) << k;
  }
  std::printf("%s: %zu of %zu features with depth\n", GetParam().frame.name.c_str(), with_depth, features_.size());
  EXPECT_EQ(with_depth, features_.WithDepth());
  EXPECT_GE(static_cast<double>(with_depth), GetParam().min_with_depth * static_cast<double>(features_.size()));
}

// Identical whatever OpenCV's thread count (DESIGN.md contract 3); timed on one thread, the target's setting.
TEST_P(OrbFrameTest, DeterministicAndTimed) {
  const int threads = cv::getNumThreads();
  cv::setNumThreads(1);
  const auto start = std::chrono::steady_clock::now();
  const FrameFeatures again = ExtractOrb(frame_.bgr, frame_.depth, K_, options_);
  const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  cv::setNumThreads(threads);
  std::printf("ExtractOrb on %s: %zu keypoints (%zu with depth) in %.1f ms on one thread\n",
              GetParam().frame.name.c_str(), again.size(), again.WithDepth(), ms);
  EXPECT_TRUE(SameFeatures(features_, again));
  EXPECT_TRUE(SameFeatures(features_, ExtractOrb(frame_.bgr, frame_.depth, K_, options_)));
}

// A grey image is used as is and gives what its BGR version gives.
TEST_P(OrbFrameTest, GreyInputMatchesBgr) {
  cv::Mat grey;
  cv::cvtColor(frame_.bgr, grey, cv::COLOR_BGR2GRAY);
  EXPECT_TRUE(SameFeatures(ExtractOrb(grey, frame_.depth, K_, options_), features_));
}

TEST_P(OrbFrameTest, NoValidDepthFlagsEveryFeature) {
  for (float value : {0.0f, std::nanf(""), 50.0f}) {
    const cv::Mat depth(frame_.bgr.size(), CV_32FC1, cv::Scalar(value));
    const FrameFeatures f = ExtractOrb(frame_.bgr, depth, K_, options_);
    EXPECT_GE(f.size(), GetParam().min_features) << value;
    EXPECT_EQ(f.WithDepth(), 0u) << value;
    for (const Eigen::Vector3f& p : f.points) EXPECT_EQ(p, Eigen::Vector3f::Zero());
  }
  EXPECT_EQ(ExtractOrb(frame_.bgr, cv::Mat(), K_, options_).WithDepth(), 0u);
}

TEST_P(OrbFrameTest, BlobRoundTripIsExact) {
  const std::string blob = EncodeFeatures(features_);
  EXPECT_EQ(blob.substr(0, 4), "RORB");
  FrameFeatures back;
  std::string error;
  ASSERT_TRUE(DecodeFeatures(blob, &back, &error)) << error;
  EXPECT_TRUE(SameFeatures(features_, back));
  EXPECT_EQ(EncodeFeatures(back), blob);
}

TEST_P(OrbFrameTest, BadBlobsAreRejected) {
  const std::string blob = EncodeFeatures(features_);
  FrameFeatures untouched;
  std::string error;
  for (size_t cut : {size_t{0}, size_t{3}, size_t{20}, blob.size() / 2, blob.size() - 1}) {
    EXPECT_FALSE(DecodeFeatures(std::string_view(blob).substr(0, cut), &untouched, &error)) << cut;
    EXPECT_FALSE(error.empty());
  }
  EXPECT_FALSE(DecodeFeatures(blob + "x", &untouched, &error));
  std::string garbled = blob;
  garbled[blob.size() / 2] ^= 0x10;
  EXPECT_FALSE(DecodeFeatures(garbled, &untouched, &error));
  EXPECT_NE(error.find("checksum"), std::string::npos) << error;
  std::string magic = blob;
  magic[0] = 'X';
  EXPECT_FALSE(DecodeFeatures(magic, &untouched, &error));
  std::string version = blob;
  version[4] = 9;
  EXPECT_FALSE(DecodeFeatures(version, &untouched, &error));
  std::string count = blob;  // a huge feature count must not be trusted
  count[16] = count[17] = count[18] = count[19] = '\xff';
  EXPECT_FALSE(DecodeFeatures(count, &untouched, &error));
  EXPECT_EQ(untouched.size(), 0u);
  EXPECT_EQ(untouched.width, 0);
}

}  // namespace recon::test
