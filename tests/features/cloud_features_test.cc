// Tests of the keyframe cloud: the checks of cloud_frame_checks.cc on real frames of the repository's
// sample_data (the fr3/teddy instance is cloud_features_teddy_test.cc, label shared), a synthetic
// tilted plane with a linear intensity ramp (the colour gradient of Park et al. eq. 10 against its
// closed form), the neighbour search against brute force, degenerate input and the options.
#include "stages/features/cloud_features.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <set>
#include <string>

#include "stages/features/cloud_steps.h"
#include "tests/features/cloud_frame_checks.h"

namespace recon {
namespace test {

// fr1/desk row 0 (undistorted) and fr3/cabinet keyframe 0 (JPEG colour) give 7,070 and 6,703
// points at 2 cm within 1.8 m (measured; teddy's frames ~1,400): bounds about +-30% around them.
// Every other threshold of the checks does not depend on the frame and holds as set for teddy
// (measured here: no point dropped for an empty FPFH, our FPFH within 0.0006 mean L1 of PCL's, of the
// PCL backend's voxels 99.7% shared and 98.7% of those with close histograms).
INSTANTIATE_TEST_SUITE_P(Sample, CloudFrameTest,
                         ::testing::Values(CloudFrameCase{DeskFrame(0), 5000, 10000},
                                           CloudFrameCase{CabinetFrame(0), 5000, 10000}),
                         CloudFrameName);

}  // namespace test

namespace {

struct Rgbd {
  cv::Mat bgr, depth;
};

// A plane through (0, 0, 1.5) with normal `plane_n`, seen by a 640x480 camera, with intensity
// a + b x (x the camera-frame coordinate of the surface point) rendered as grey.
Rgbd RenderRamp(const Eigen::Vector3d& plane_n, double a, double b, const Intrinsics& K) {
  Rgbd f;
  f.depth = cv::Mat(K.height, K.width, CV_32F);
  f.bgr = cv::Mat(K.height, K.width, CV_8UC3);
  const Eigen::Vector3d origin(0, 0, 1.5);
  for (int v = 0; v < K.height; ++v) {
    for (int u = 0; u < K.width; ++u) {
      const Eigen::Vector3d ray = K.Backproject(u, v, 1.0);
      const double s = plane_n.dot(origin) / plane_n.dot(ray);
      const Eigen::Vector3d x = s * ray;
      f.depth.at<float>(v, u) = static_cast<float>(x.z());
      const double grey = std::clamp(a + b * x.x(), 0.0, 1.0) * 255.0;
      f.bgr.at<cv::Vec3b>(v, u) = cv::Vec3b::all(static_cast<uint8_t>(std::lround(grey)));
    }
  }
  return f;
}

TEST(CloudFeaturesTest, GradientRecoversALinearRampOnATiltedPlane) {
  Intrinsics K = test::TumFr3();
  const Eigen::Vector3d plane_n = Eigen::Vector3d(0.3, -0.2, -1.0).normalized();
  const double a = 0.5, b = 0.4;  // intensity per metre of x; spans ~0.2..0.8 over the view
  const Rgbd f = RenderRamp(plane_n, a, b, K);
  const CloudFeatures c = ComputeCloudFeatures(f.bgr, f.depth, K, CloudOptions());
  ASSERT_GT(c.size(), 1000u);
  // The ramp's gradient on the plane: b e_x projected on the tangent plane.
  const Eigen::Vector3f n = plane_n.cast<float>();
  const Eigen::Vector3f expected = static_cast<float>(b) * (Eigen::Vector3f::UnitX() - n.x() * n);
  size_t good = 0, interior = 0;
  for (size_t i = 0; i < c.size(); ++i) {
    EXPECT_NEAR(std::abs(c.normals[i].dot(n)), 1.0f, 1e-3f);
    // Away from the image border the neighbourhoods are full discs.
    const Eigen::Vector2d px = K.Project(c.points[i].cast<double>());
    if (px.x() < 40 || px.x() > K.width - 40 || px.y() < 40 || px.y() > K.height - 40) continue;
    ++interior;
    if ((c.colour_gradient[i] - expected).norm() < 0.1f * expected.norm()) ++good;
  }
  ASSERT_GT(interior, 500u);
  EXPECT_GT(good, interior * 95 / 100) << good << " of " << interior;
}

// Every pair within the outer radius once, split correctly at the inner one, against brute force.
TEST(CloudStepsTest, NeighboursAreEveryPairOnce) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> uniform(-0.3f, 0.3f);
  cloud::VoxelCloud v;
  for (int i = 0; i < 1500; ++i) {
    v.points.emplace_back(uniform(rng), uniform(rng), 1.0f + uniform(rng));
    v.intensity.push_back(0.5f);
  }
  v.points.push_back(v.points[10]);  // a duplicate: distance 0 is a pair too
  v.intensity.push_back(0.5f);
  const double inner = 0.05, outer = 0.1;
  const cloud::Neighbours nb = cloud::FindNeighbours(v, outer, inner);
  EXPECT_EQ(nb.inner_radius, inner);
  EXPECT_EQ(nb.outer_radius, outer);
  std::set<std::pair<int, int>> found;
  for (size_t i = 0; i < v.points.size(); ++i) {
    for (int k = nb.begin[i]; k < nb.end[i]; ++k) {
      const int j = nb.other[k];
      ASSERT_NE(j, static_cast<int>(i));
      const float d = (v.points[i] - v.points[j]).norm();
      ASSERT_LE(d, outer + 1e-6);
      if (k < nb.inner_end[i]) ASSERT_LE(d, inner + 1e-6);
      else ASSERT_GT(d, inner - 1e-6);
      ASSERT_TRUE(found.insert({std::min<int>(i, j), std::max<int>(i, j)}).second) << "pair twice";
    }
  }
  size_t expected = 0;
  for (size_t i = 0; i < v.points.size(); ++i)
    for (size_t j = i + 1; j < v.points.size(); ++j)
      expected += (v.points[i] - v.points[j]).squaredNorm() <= static_cast<float>(outer * outer);
  EXPECT_EQ(found.size(), expected);
  EXPECT_TRUE(found.count({10, static_cast<int>(v.points.size()) - 1}));
}

TEST(CloudFeaturesTest, DegenerateDepthGivesEmptyOrTinyCloud) {
  const Intrinsics K = test::TumFr3();
  const CloudOptions options;
  EXPECT_EQ(ComputeCloudFeatures(cv::Mat(), cv::Mat(), K, options).size(), 0u);
  const cv::Mat bgr(480, 640, CV_8UC3, cv::Scalar::all(128));
  EXPECT_EQ(ComputeCloudFeatures(bgr, cv::Mat::zeros(480, 640, CV_32F), K, options).size(), 0u);
  const cv::Mat nan(480, 640, CV_32F, cv::Scalar(std::numeric_limits<float>::quiet_NaN()));
  EXPECT_EQ(ComputeCloudFeatures(bgr, nan, K, options).size(), 0u);
  cv::Mat patch = cv::Mat::zeros(480, 640, CV_32F);
  patch(cv::Rect(300, 200, 3, 3)).setTo(1.2f);
  EXPECT_LE(ComputeCloudFeatures(bgr, patch, K, options).size(), 9u);
  cv::Mat out_of_range(480, 640, CV_32F, cv::Scalar(9.0f));
  EXPECT_EQ(ComputeCloudFeatures(bgr, out_of_range, K, options).size(), 0u);
}

TEST(CloudFeaturesTest, OptionsCheckNamesTheField) {
  CloudOptions o;
  EXPECT_NO_THROW(o.Check());
  o.voxel_size = 0;
  try {
    o.Check();
    FAIL() << "voxel_size 0 accepted";
  } catch (const OptionError& e) {
    EXPECT_EQ(e.key(), "voxel_size");
  }
  o = CloudOptions();
  o.max_depth = o.min_depth;
  EXPECT_THROW(o.Check(), OptionError);
  o = CloudOptions();
  o.pixel_stride = 0;
  EXPECT_THROW(o.Check(), OptionError);
  o = CloudOptions();
  o.fpfh = "sometimes";
  try {
    o.Check();
    FAIL() << "fpfh 'sometimes' accepted";
  } catch (const OptionError& e) {
    EXPECT_EQ(e.key(), "fpfh");
  }
  EXPECT_EQ(FieldNames([&](OptionVisitor& v) { o.Describe(v); }).size(), 9u);
}

}  // namespace
}  // namespace recon
