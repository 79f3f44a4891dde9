#include "tests/features/cloud_frame_checks.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <set>
#include <tuple>
#include <vector>

#include "stages/features/cloud_steps.h"

namespace recon::test {

CloudOptions WithFpfh() {
  CloudOptions o;
  o.fpfh = "always";
  return o;
}

void CloudFrameTest::SetUp() {
  frame_ = GetParam().frame.Load();
  ASSERT_FALSE(frame_.depth.empty());
  K_ = GetParam().frame.K();
}

CloudFeatures CloudFrameTest::Compute(const CloudOptions& options) const {
  return ComputeCloudFeatures(frame_.bgr, frame_.depth, K_, options);
}

const CloudFeatures& CloudFrameTest::Cloud() const {
  static std::map<std::string, CloudFeatures> clouds;
  const std::string& name = GetParam().frame.name;
  auto it = clouds.find(name);
  if (it == clouds.end()) it = clouds.emplace(name, Compute(WithFpfh())).first;
  return it->second;
}

TEST_P(CloudFrameTest, AFewThousandPointsWithConsistentArrays) {
  const CloudFeatures& c = Cloud();
  std::printf("%s: %zu points\n", GetParam().frame.name.c_str(), c.size());
  EXPECT_GT(c.size(), GetParam().min_points);
  EXPECT_LT(c.size(), GetParam().max_points);
  EXPECT_EQ(c.normals.size(), c.size());
  EXPECT_EQ(c.intensity.size(), c.size());
  EXPECT_EQ(c.colour_gradient.size(), c.size());
  EXPECT_EQ(c.fpfh.size(), c.size());
  EXPECT_DOUBLE_EQ(c.voxel_size, 0.02);
}

TEST_P(CloudFrameTest, NormalsAreUnitAndFaceTheCamera) {
  const CloudFeatures& c = Cloud();
  ASSERT_GT(c.size(), 0u);
  for (size_t i = 0; i < c.size(); ++i) {
    ASSERT_NEAR(c.normals[i].norm(), 1.0f, 1e-4f) << i;
    ASSERT_LE(c.normals[i].dot(c.points[i]), 0.0f) << i;
  }
}

TEST_P(CloudFrameTest, FpfhRowsAreFiniteAndSumTo300) {
  const CloudFeatures& c = Cloud();
  ASSERT_GT(c.size(), 0u);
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

TEST_P(CloudFrameTest, PointsAreSpacedByTheVoxelGrid) {
  const CloudFeatures& c = Cloud();
  ASSERT_GT(c.size(), 0u);
  const float voxel = static_cast<float>(c.voxel_size);
  // A voxel's centroid lies inside its voxel, and every voxel gives at most one point (a centroid
  // on a face may round into the next voxel, hence the allowance).
  std::set<std::array<int, 3>> cells;
  const float inv_voxel = 1.0f / voxel;
  for (const Eigen::Vector3f& p : c.points) {
    cells.insert({static_cast<int>(std::floor(p.x() * inv_voxel)), static_cast<int>(std::floor(p.y() * inv_voxel)),
                  static_cast<int>(std::floor(p.z() * inv_voxel))});
    // Centroids of pixels within [min_depth, max_depth].
    ASSERT_GE(p.z(), CloudOptions().min_depth - 1e-4);
    ASSERT_LE(p.z(), CloudOptions().max_depth + 1e-4);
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
  std::printf("%s: %zu cells for %zu points, median nearest neighbour %.4f m\n", GetParam().frame.name.c_str(),
              cells.size(), c.size(), median);
  EXPECT_GT(median, 0.5f * voxel);
  EXPECT_LT(median, 1.2f * voxel);
}

TEST_P(CloudFrameTest, IntensityInRangeAndGradientOnTangentPlane) {
  const CloudFeatures& c = Cloud();
  ASSERT_GT(c.size(), 0u);
  size_t nonzero = 0;
  for (size_t i = 0; i < c.size(); ++i) {
    ASSERT_GE(c.intensity[i], 0.0f);
    ASSERT_LE(c.intensity[i], 1.0f);
    const Eigen::Vector3f& d = c.colour_gradient[i];
    ASSERT_TRUE(d.allFinite()) << i;
    ASSERT_LE(std::abs(d.dot(c.normals[i])), 1e-4f * std::max(1.0f, d.norm())) << i;
    if (d.norm() > 0) ++nonzero;
  }
  std::printf("%s: %zu of %zu points with a nonzero gradient\n", GetParam().frame.name.c_str(), nonzero, c.size());
  EXPECT_GT(nonzero, c.size() * 9 / 10);
}

// The steps against the PCL classes they reproduce.
TEST_P(CloudFrameTest, DownsampleMatchesPclVoxelGrid) {
  const CloudOptions options;
  const cloud::VoxelCloud mine = cloud::Downsample(frame_.bgr, frame_.depth, K_, options);
  const cloud::VoxelCloud pcl = cloud::DownsamplePcl(frame_.bgr, frame_.depth, K_, options);
  ASSERT_GT(mine.points.size(), GetParam().min_points);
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

TEST_P(CloudFrameTest, NormalsAndFpfhMatchPcl) {
  const CloudOptions o;
  const cloud::VoxelCloud v = cloud::Downsample(frame_.bgr, frame_.depth, K_, o);
  ASSERT_GT(v.points.size(), GetParam().min_points);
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
  std::printf("%s: FPFH against PCL's: mean L1 %.5f over %zu points, %zu above 1\n", GetParam().frame.name.c_str(),
              total / counted, counted, off);
  EXPECT_LT(total / counted, 0.02);  // of a row sum of 300
  EXPECT_LT(off, counted / 1000 + 1);
}

TEST_P(CloudFrameTest, PixelStrideThinsTheInput) {
  CloudOptions o;
  o.pixel_stride = 4;
  const CloudFeatures c = Compute(o);
  std::printf("%s: %zu points at pixel stride 4, %zu at 1\n", GetParam().frame.name.c_str(), c.size(), Cloud().size());
  // A 2 cm voxel at 1 m spans ~10 px: a 4 px stride still samples most voxels, but fewer.
  EXPECT_GT(c.size(), Cloud().size() / 4);
  EXPECT_LT(c.size(), Cloud().size());
}

// FPFH over a smaller radius than the normals: the steps read the inner part of the pair lists.
TEST_P(CloudFrameTest, RadiiInEitherOrder) {
  CloudOptions o = WithFpfh();
  o.normal_radius = 0.06;
  o.fpfh_radius = 0.04;
  const CloudFeatures c = Compute(o);
  ASSERT_GT(c.size(), GetParam().min_points);
  for (size_t i = 0; i < c.size(); ++i) {
    float sum = 0;
    for (float h : c.fpfh[i]) sum += h;
    ASSERT_NEAR(sum, 300.0f, 0.1f) << i;
    ASSERT_NEAR(c.normals[i].norm(), 1.0f, 1e-4f) << i;
  }
}

TEST_P(CloudFrameTest, DeterministicBytes) {
  const std::string first = EncodeCloud(Compute(WithFpfh()));
  ASSERT_GT(Cloud().size(), 0u);
  EXPECT_EQ(first, EncodeCloud(Cloud()));
  EXPECT_EQ(first, EncodeCloud(Compute(WithFpfh())));
  const std::string lazy = EncodeCloud(Compute(CloudOptions()));
  EXPECT_EQ(lazy, EncodeCloud(Compute(CloudOptions())));
}

TEST_P(CloudFrameTest, BlobRoundTripIsExact) {
  const CloudFeatures& c = Cloud();
  ASSERT_GT(c.size(), 0u);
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

TEST_P(CloudFrameTest, TruncatedOrGarbledBlobIsRejected) {
  ASSERT_GT(Cloud().size(), 0u);
  const std::string blob = EncodeCloud(Cloud());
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

// cloud.fpfh "on_demand" (the default) leaves the FPFH out; EnsureFpfh then computes what "always"
// would have put there, for the points both keep.
TEST_P(CloudFrameTest, OnDemandFpfhMatchesTheAlwaysCloud) {
  const CloudFeatures lazy = Compute(CloudOptions());
  const CloudFeatures& eager = Cloud();
  ASSERT_GT(eager.size(), 0u);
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
  std::printf("%s: on demand %zu points, always %zu; %zu histograms the same\n", GetParam().frame.name.c_str(),
              lazy.size(), eager.size(), same);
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

TEST_P(CloudFrameTest, PclBackendGivesTheSameCloud) {
  CloudOptions pcl;
  pcl.backend = "pcl";  // the reference backend computes FPFH whatever cloud.fpfh says
  const CloudFeatures& ours = Cloud();
  const CloudFeatures theirs = Compute(pcl);
  ASSERT_GT(ours.size(), GetParam().min_points);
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
  std::printf("%s: PCL backend %zu points, ours %zu; %zu in the same voxel, %zu of them with close FPFH\n",
              GetParam().frame.name.c_str(), theirs.size(), ours.size(), matched, close_fpfh);
  EXPECT_GE(matched, theirs.size() * 99 / 100);
  EXPECT_GE(close_fpfh, matched * 97 / 100);
}

}  // namespace recon::test
