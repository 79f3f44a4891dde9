// Tests of the keyframe cloud: a real TUM fr3/teddy frame (geometry and descriptor invariants), a
// synthetic tilted plane with a linear intensity ramp (the colour gradient of Park et al. eq. 10
// against its closed form), determinism, the cache blob, and degenerate input.
#include "stages/features/cloud_features.h"

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <fstream>
#include <limits>
#include <map>
#include <numeric>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <tuple>

#include "stages/features/cloud_steps.h"
#include "tests/support/test_support.h"

namespace recon {
namespace {

Intrinsics TeddyIntrinsics() {
  Intrinsics K;
  K.fx = 535.4, K.fy = 539.2, K.cx = 320.1, K.cy = 247.6;
  return K;
}

struct Rgbd {
  cv::Mat bgr, depth;
};

// Frame `index` of the teddy subset's associations.txt (depth PNG / 5000 = metres).
Rgbd LoadTeddy(int index) {
  const auto dir = test::SharedDataDir() / "rgbd_dataset_freiburg3_teddy_200frames";
  std::ifstream list(dir / "associations.txt");
  int row = 0;
  for (std::string line; std::getline(list, line);) {
    if (line.empty() || line[0] == '#' || row++ < index) continue;
    std::istringstream fields(line);
    double t_rgb = 0, t_depth = 0;
    std::string rgb, depth;
    fields >> t_rgb >> rgb >> t_depth >> depth;
    Rgbd f;
    f.bgr = cv::imread((dir / rgb).string(), cv::IMREAD_COLOR);
    cv::imread((dir / depth).string(), cv::IMREAD_UNCHANGED).convertTo(f.depth, CV_32F, 1.0 / 5000);
    return f;
  }
  return {};
}

// Options that compute FPFH in the cloud (cloud.fpfh "always"), for the tests that read them.
CloudOptions WithFpfh() {
  CloudOptions o;
  o.fpfh = "always";
  return o;
}

// The teddy frame's cloud, computed once for the tests that only read it.
const CloudFeatures& TeddyCloud() {
  static const CloudFeatures cloud = [] {
    const Rgbd f = LoadTeddy(20);
    EXPECT_FALSE(f.depth.empty()) << "teddy frame not found under " << test::SharedDataDir();
    return ComputeCloudFeatures(f.bgr, f.depth, TeddyIntrinsics(), WithFpfh());
  }();
  return cloud;
}

TEST(CloudFeaturesTest, TeddyHasAFewThousandPointsWithConsistentArrays) {
  const CloudFeatures& c = TeddyCloud();
  // Within cloud.max_depth (1.8 m) frame 20 holds the bear and its box: ~1,400 points at 2 cm.
  EXPECT_GT(c.size(), 1000u);
  EXPECT_LT(c.size(), 20000u);
  EXPECT_EQ(c.normals.size(), c.size());
  EXPECT_EQ(c.intensity.size(), c.size());
  EXPECT_EQ(c.colour_gradient.size(), c.size());
  EXPECT_EQ(c.fpfh.size(), c.size());
  EXPECT_DOUBLE_EQ(c.voxel_size, 0.02);
}

TEST(CloudFeaturesTest, TeddyNormalsAreUnitAndFaceTheCamera) {
  const CloudFeatures& c = TeddyCloud();
  for (size_t i = 0; i < c.size(); ++i) {
    ASSERT_NEAR(c.normals[i].norm(), 1.0f, 1e-4f) << i;
    ASSERT_LE(c.normals[i].dot(c.points[i]), 0.0f) << i;
  }
}

TEST(CloudFeaturesTest, TeddyFpfhRowsAreFiniteAndSumTo300) {
  const CloudFeatures& c = TeddyCloud();
  for (size_t i = 0; i < c.size(); ++i) {
    float sum = 0;
    for (float h : c.fpfh[i]) {
      ASSERT_TRUE(std::isfinite(h)) << i;
      ASSERT_GE(h, 0.0f) << i;
      sum += h;
    }
    // Three sub-histograms (11 bins each), each normalised to 100 by PCL.
    ASSERT_NEAR(sum, 300.0f, 0.1f) << i;
  }
}

TEST(CloudFeaturesTest, TeddyPointsAreSpacedByTheVoxelGrid) {
  const CloudFeatures& c = TeddyCloud();
  const float voxel = static_cast<float>(c.voxel_size);
  // A voxel's centroid lies inside its voxel, and every voxel gives at most one point (a centroid
  // on a face may round into the next voxel, hence the allowance).
  std::set<std::array<int, 3>> cells;
  const float inv_voxel = 1.0f / voxel;
  for (const Eigen::Vector3f& p : c.points) {
    cells.insert({static_cast<int>(std::floor(p.x() * inv_voxel)), static_cast<int>(std::floor(p.y() * inv_voxel)),
                  static_cast<int>(std::floor(p.z() * inv_voxel))});
    ASSERT_GE(p.z(), 0.1f);
    ASSERT_LE(p.z(), 4.0f);
  }
  EXPECT_GE(cells.size(), c.size() - c.size() / 1000);
  // Neighbouring centroids sit about a voxel apart; a surface crossing a voxel face near its
  // corner brings two closer, so only the median is held to the spacing.
  std::vector<float> nearest(c.size(), std::numeric_limits<float>::infinity());
  for (size_t i = 0; i < c.size(); ++i)
    for (size_t j = i + 1; j < c.size(); ++j) {
      const float d = (c.points[i] - c.points[j]).squaredNorm();
      nearest[i] = std::min(nearest[i], d);
      nearest[j] = std::min(nearest[j], d);
    }
  std::nth_element(nearest.begin(), nearest.begin() + nearest.size() / 2, nearest.end());
  const float median = std::sqrt(nearest[nearest.size() / 2]);
  EXPECT_GT(median, 0.5f * voxel);
  EXPECT_LT(median, 1.2f * voxel);
}

TEST(CloudFeaturesTest, TeddyIntensityInRangeAndGradientOnTangentPlane) {
  const CloudFeatures& c = TeddyCloud();
  size_t nonzero = 0;
  for (size_t i = 0; i < c.size(); ++i) {
    ASSERT_GE(c.intensity[i], 0.0f);
    ASSERT_LE(c.intensity[i], 1.0f);
    const Eigen::Vector3f& d = c.colour_gradient[i];
    ASSERT_TRUE(d.allFinite()) << i;
    ASSERT_LE(std::abs(d.dot(c.normals[i])), 1e-4f * std::max(1.0f, d.norm())) << i;
    if (d.norm() > 0) ++nonzero;
  }
  EXPECT_GT(nonzero, c.size() * 9 / 10);
}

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
  Intrinsics K = TeddyIntrinsics();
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

// The steps against the PCL classes they reproduce, on the teddy frame.
TEST(CloudStepsTest, DownsampleMatchesPclVoxelGrid) {
  const Rgbd f = LoadTeddy(20);
  const CloudOptions options;
  const cloud::VoxelCloud mine = cloud::Downsample(f.bgr, f.depth, TeddyIntrinsics(), options);
  const cloud::VoxelCloud pcl = cloud::DownsamplePcl(f.bgr, f.depth, TeddyIntrinsics(), options);
  ASSERT_EQ(mine.points.size(), pcl.points.size());
  // Same voxels in another order: every centroid has PCL's within 10 um (PCL sums in float),
  // searched in the cells around its own.
  const float inv_leaf = static_cast<float>(1.0 / options.voxel_size);
  const auto cell_of = [&](const Eigen::Vector3f& p) {
    const Eigen::Vector3f q = p * inv_leaf;
    return std::array<int, 3>{static_cast<int>(std::floor(q.x())), static_cast<int>(std::floor(q.y())),
                              static_cast<int>(std::floor(q.z()))};
  };
  std::map<std::array<int, 3>, std::vector<size_t>> pcl_cells;
  for (size_t i = 0; i < pcl.points.size(); ++i) pcl_cells[cell_of(pcl.points[i])].push_back(i);
  for (size_t i = 0; i < mine.points.size(); ++i) {
    const std::array<int, 3> c = cell_of(mine.points[i]);
    bool found = false;
    for (int dz = -1; dz <= 1 && !found; ++dz)
      for (int dy = -1; dy <= 1 && !found; ++dy)
        for (int dx = -1; dx <= 1 && !found; ++dx) {
          const auto it = pcl_cells.find({c[0] + dx, c[1] + dy, c[2] + dz});
          if (it == pcl_cells.end()) continue;
          for (const size_t j : it->second)
            found = found || ((mine.points[i] - pcl.points[j]).norm() < 1e-5f &&
                              std::abs(mine.intensity[i] - pcl.intensity[j]) < 1e-5f);
        }
    ASSERT_TRUE(found) << "voxel " << i << " at " << mine.points[i].transpose();
  }
}

TEST(CloudStepsTest, NormalsAndFpfhMatchPcl) {
  const Rgbd f = LoadTeddy(20);
  const CloudOptions o;
  const cloud::VoxelCloud v = cloud::Downsample(f.bgr, f.depth, TeddyIntrinsics(), o);
  const cloud::Neighbours nb = cloud::FindNeighbours(v, o.normal_radius, o.fpfh_radius);
  const auto normals = cloud::EstimateNormals(v, nb, o.normal_radius);
  const auto pcl_normals = cloud::EstimateNormalsPcl(v, o.normal_radius);
  ASSERT_EQ(normals.size(), pcl_normals.size());
  for (size_t i = 0; i < normals.size(); ++i) {
    ASSERT_EQ(normals[i].allFinite(), pcl_normals[i].allFinite()) << i;
    if (!normals[i].allFinite()) continue;
    ASSERT_GT(normals[i].dot(pcl_normals[i]), 0.999f) << i;
  }
  // PCL's FPFH on the same normals. Bins can differ where a feature falls on a bin edge (float
  // rounding of a different but equivalent evaluation), so a few points differ a little.
  const auto fpfh = cloud::ComputeFpfh(v, normals, nb, o.fpfh_radius);
  const auto pcl_fpfh = cloud::ComputeFpfhPcl(v, normals, o.fpfh_radius);
  double total = 0;
  size_t off = 0, counted = 0;
  for (size_t i = 0; i < fpfh.size(); ++i) {
    if (!normals[i].allFinite()) continue;
    double l1 = 0;
    for (int b = 0; b < kFpfhSize; ++b) l1 += std::abs(fpfh[i][b] - pcl_fpfh[i][b]);
    total += l1;
    off += l1 > 1.0;
    ++counted;
  }
  EXPECT_LT(total / counted, 0.02);  // of a row sum of 300
  EXPECT_LT(off, counted / 1000 + 1);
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

TEST(CloudFeaturesTest, PixelStrideThinsTheInput) {
  const Rgbd f = LoadTeddy(20);
  CloudOptions o;
  o.pixel_stride = 4;
  const CloudFeatures c = ComputeCloudFeatures(f.bgr, f.depth, TeddyIntrinsics(), o);
  // A 2 cm voxel at 1 m spans ~10 px: a 4 px stride still samples most voxels, but fewer.
  EXPECT_GT(c.size(), TeddyCloud().size() / 4);
  EXPECT_LT(c.size(), TeddyCloud().size());
}

// FPFH over a smaller radius than the normals: the steps read the inner part of the pair lists.
TEST(CloudFeaturesTest, RadiiInEitherOrder) {
  const Rgbd f = LoadTeddy(20);
  CloudOptions o = WithFpfh();
  o.normal_radius = 0.06;
  o.fpfh_radius = 0.04;
  const CloudFeatures c = ComputeCloudFeatures(f.bgr, f.depth, TeddyIntrinsics(), o);
  ASSERT_GT(c.size(), 1000u);
  for (size_t i = 0; i < c.size(); ++i) {
    float sum = 0;
    for (float h : c.fpfh[i]) sum += h;
    ASSERT_NEAR(sum, 300.0f, 0.1f) << i;
    ASSERT_NEAR(c.normals[i].norm(), 1.0f, 1e-4f) << i;
  }
}

TEST(CloudFeaturesTest, DeterministicBytes) {
  const Rgbd f = LoadTeddy(20);
  const std::string first = EncodeCloud(ComputeCloudFeatures(f.bgr, f.depth, TeddyIntrinsics(), WithFpfh()));
  EXPECT_EQ(first, EncodeCloud(TeddyCloud()));
  EXPECT_EQ(first, EncodeCloud(ComputeCloudFeatures(f.bgr, f.depth, TeddyIntrinsics(), WithFpfh())));
  const std::string lazy = EncodeCloud(ComputeCloudFeatures(f.bgr, f.depth, TeddyIntrinsics(), CloudOptions()));
  EXPECT_EQ(lazy, EncodeCloud(ComputeCloudFeatures(f.bgr, f.depth, TeddyIntrinsics(), CloudOptions())));
}

TEST(CloudFeaturesTest, BlobRoundTripIsExact) {
  const CloudFeatures& c = TeddyCloud();
  const std::string blob = EncodeCloud(c);
  CloudFeatures back;
  std::string error;
  ASSERT_TRUE(DecodeCloud(blob, &back, &error)) << error;
  EXPECT_EQ(back.voxel_size, c.voxel_size);
  EXPECT_EQ(back.points, c.points);
  EXPECT_EQ(back.normals, c.normals);
  EXPECT_EQ(back.intensity, c.intensity);
  EXPECT_EQ(back.colour_gradient, c.colour_gradient);
  EXPECT_EQ(back.fpfh, c.fpfh);
  EXPECT_EQ(EncodeCloud(back), blob);

  CloudFeatures empty;
  empty.voxel_size = 0.05;
  ASSERT_TRUE(DecodeCloud(EncodeCloud(empty), &back, &error)) << error;
  EXPECT_EQ(back.size(), 0u);
  EXPECT_EQ(back.voxel_size, 0.05);
}

TEST(CloudFeaturesTest, TruncatedOrGarbledBlobIsRejected) {
  const std::string blob = EncodeCloud(TeddyCloud());
  CloudFeatures out;
  out.voxel_size = 123;
  std::string error;
  for (size_t size : {size_t{0}, size_t{3}, size_t{23}, size_t{40}, blob.size() / 2, blob.size() - 1}) {
    EXPECT_FALSE(DecodeCloud(std::string_view(blob).substr(0, size), &out, &error)) << size;
    EXPECT_FALSE(error.empty());
  }
  EXPECT_FALSE(DecodeCloud(blob + "x", &out, &error));
  for (size_t at : {size_t{0}, size_t{5}, size_t{9}, size_t{17}, blob.size() / 3, blob.size() - 1}) {
    std::string garbled = blob;
    garbled[at] = static_cast<char>(garbled[at] ^ 0x5a);
    EXPECT_FALSE(DecodeCloud(garbled, &out, &error)) << at;
  }
  // A huge count must not overflow the size check.
  std::string huge = blob;
  for (int k = 8; k < 16; ++k) huge[k] = '\xff';
  EXPECT_FALSE(DecodeCloud(huge, &out, &error));
  EXPECT_EQ(out.voxel_size, 123) << "a rejected blob must leave the output untouched";
}

TEST(CloudFeaturesTest, DegenerateDepthGivesEmptyOrTinyCloud) {
  const Intrinsics K = TeddyIntrinsics();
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

// cloud.fpfh "on_demand" (the default) leaves the FPFH out; EnsureFpfh then computes what "always"
// would have put there, for the points both keep.
TEST(CloudFeaturesTest, OnDemandFpfhMatchesTheAlwaysCloud) {
  const Rgbd f = LoadTeddy(20);
  const CloudFeatures lazy = ComputeCloudFeatures(f.bgr, f.depth, TeddyIntrinsics(), CloudOptions());
  const CloudFeatures& eager = TeddyCloud();
  EXPECT_TRUE(lazy.fpfh.empty());
  EXPECT_FALSE(lazy.has_fpfh());
  EXPECT_DOUBLE_EQ(lazy.fpfh_radius, CloudOptions().fpfh_radius);
  // The blob keeps the radius and the absence of FPFH.
  CloudFeatures back;
  std::string error;
  ASSERT_TRUE(DecodeCloud(EncodeCloud(lazy), &back, &error)) << error;
  EXPECT_TRUE(back.fpfh.empty());
  EXPECT_EQ(back.size(), lazy.size());
  EXPECT_DOUBLE_EQ(back.fpfh_radius, lazy.fpfh_radius);
  // "always" drops the points whose histogram is empty; "on_demand" keeps every point with a normal.
  ASSERT_GE(lazy.size(), eager.size());
  EXPECT_LT(lazy.size() - eager.size(), eager.size() / 100 + 1);
  CloudFeatures ensured = lazy;
  EnsureFpfh(&ensured);
  ASSERT_TRUE(ensured.has_fpfh());
  std::map<std::tuple<float, float, float>, size_t> index;
  for (size_t k = 0; k < ensured.size(); ++k) index[{ensured.points[k].x(), ensured.points[k].y(), ensured.points[k].z()}] = k;
  size_t same = 0;
  for (size_t k = 0; k < eager.size(); ++k) {
    const auto it = index.find({eager.points[k].x(), eager.points[k].y(), eager.points[k].z()});
    ASSERT_NE(it, index.end()) << "point " << k << " of the always-cloud is missing on demand";
    float diff = 0;
    for (int b = 0; b < kFpfhSize; ++b) diff = std::max(diff, std::abs(eager.fpfh[k][b] - ensured.fpfh[it->second][b]));
    same += diff < 1e-3f;
  }
  // Neighbourhoods differ only by the few dropped points.
  EXPECT_GT(same, eager.size() * 97 / 100) << same << " of " << eager.size();
  // A cloud that has its FPFH, or no radius, is left alone.
  CloudFeatures again = ensured;
  EnsureFpfh(&again);
  EXPECT_EQ(again.fpfh, ensured.fpfh);
  CloudFeatures no_radius = lazy;
  no_radius.fpfh_radius = 0;
  EnsureFpfh(&no_radius);
  EXPECT_TRUE(no_radius.fpfh.empty());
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

namespace recon {
namespace {

TEST(CloudFeaturesTest, PclBackendGivesTheSameCloud) {
  const Rgbd f = LoadTeddy(40);
  ASSERT_FALSE(f.depth.empty());
  CloudOptions pcl;
  pcl.backend = "pcl";
  const CloudFeatures ours = ComputeCloudFeatures(f.bgr, f.depth, TeddyIntrinsics(), WithFpfh());
  const CloudFeatures theirs = ComputeCloudFeatures(f.bgr, f.depth, TeddyIntrinsics(), pcl);
  ASSERT_GT(ours.size(), 1000u);
  // The same voxels survive (PCL orders them differently, and a handful of ties may differ).
  EXPECT_NEAR(static_cast<double>(theirs.size()), static_cast<double>(ours.size()), 0.01 * ours.size());
  std::map<std::tuple<int, int, int>, size_t> index;
  for (size_t k = 0; k < ours.size(); ++k)
    index[{static_cast<int>(std::floor(ours.points[k].x() / 0.02)), static_cast<int>(std::floor(ours.points[k].y() / 0.02)),
           static_cast<int>(std::floor(ours.points[k].z() / 0.02))}] = k;
  size_t matched = 0, close_fpfh = 0;
  for (size_t k = 0; k < theirs.size(); ++k) {
    const auto it = index.find({static_cast<int>(std::floor(theirs.points[k].x() / 0.02)),
                                static_cast<int>(std::floor(theirs.points[k].y() / 0.02)),
                                static_cast<int>(std::floor(theirs.points[k].z() / 0.02))});
    if (it == index.end()) continue;
    ++matched;
    double l1 = 0;
    for (int b = 0; b < kFpfhSize; ++b) l1 += std::abs(theirs.fpfh[k][b] - ours.fpfh[it->second][b]);
    close_fpfh += l1 < 3.0;  // 1% of a row's sum of 300
  }
  EXPECT_GE(matched, theirs.size() * 99 / 100);
  EXPECT_GE(close_fpfh, matched * 97 / 100);
}

}  // namespace
}  // namespace recon
