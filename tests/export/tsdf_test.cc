// TSDF fusion and marching cubes against exact geometry: spheres ray-cast here (closed, fully
// observed surfaces) and the synthetic room of pipeline/synth (Chamfer distances both ways).
#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <random>
#include <unordered_map>

#include "pipeline/synth/synth.h"
#include "stages/export/marching_cubes.h"
#include "stages/export/mesh_cleanup.h"
#include "stages/export/tsdf.h"
#include "tests/support/mesh_distance.h"

namespace recon {
namespace {

using test::DistanceStats;
using test::Summarise;
using test::TriangleGrid;

struct Sphere {
  Eigen::Vector3d centre;
  double radius;
};

Intrinsics SmallCamera() {
  Intrinsics K;
  K.width = 320, K.height = 240, K.fx = K.fy = 300, K.cx = 159.5, K.cy = 119.5;
  return K;
}

// A camera at `eye` looking at `target` (z forward, y roughly down the world z axis).
Eigen::Isometry3d LookAt(const Eigen::Vector3d& eye, const Eigen::Vector3d& target) {
  const Eigen::Vector3d z = (target - eye).normalized();
  const Eigen::Vector3d up = std::abs(z.z()) > 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitZ();
  const Eigen::Vector3d x = z.cross(-up).normalized();
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  pose.linear() << x, z.cross(x), z;
  pose.translation() = eye;
  return pose;
}

// Exact depth (z, m) of spheres seen from outside; colour: grey.
void RenderSpheres(const std::vector<Sphere>& spheres, const Intrinsics& K, const Eigen::Isometry3d& world_from_cam,
                   cv::Mat* depth, cv::Mat* bgr) {
  *depth = cv::Mat::zeros(K.height, K.width, CV_32FC1);
  *bgr = cv::Mat(K.height, K.width, CV_8UC3, cv::Scalar(60, 120, 200));
  const Eigen::Vector3d o = world_from_cam.translation();
  for (int v = 0; v < K.height; ++v)
    for (int u = 0; u < K.width; ++u) {
      const Eigen::Vector3d ray((u - K.cx) / K.fx, (v - K.cy) / K.fy, 1.0);
      const Eigen::Vector3d dir = world_from_cam.linear() * ray.normalized();
      double best = 0;
      for (const Sphere& s : spheres) {
        const double b = dir.dot(o - s.centre), c = (o - s.centre).squaredNorm() - s.radius * s.radius;
        if (b * b - c < 0) continue;
        const double t = -b - std::sqrt(b * b - c);
        if (t > 0 && (best == 0 || t < best)) best = t;
      }
      depth->at<float>(v, u) = static_cast<float>(best / ray.norm());
    }
}

// Integrates `views` views of the spheres from a Fibonacci sphere of directions around `centre`.
void IntegrateSpheres(const std::vector<Sphere>& spheres, const Eigen::Vector3d& centre, double distance, int views,
                      TsdfVolume* volume) {
  const Intrinsics K = SmallCamera();
  for (int i = 0; i < views; ++i) {
    const double z = 1 - (2 * i + 1.0) / views, r = std::sqrt(1 - z * z), phi = i * 2.399963229728653;
    const Eigen::Vector3d eye = centre + distance * Eigen::Vector3d(r * std::cos(phi), r * std::sin(phi), z);
    const Eigen::Isometry3d pose = LookAt(eye, centre);
    cv::Mat depth, bgr;
    RenderSpheres(spheres, K, pose, &depth, &bgr);
    volume->Integrate(depth, bgr, K, pose);
  }
}

// Directed edge counts of a mesh; a closed, consistently oriented mesh has each edge once per direction.
std::map<std::pair<int, int>, int> DirectedEdges(const Mesh& mesh) {
  std::map<std::pair<int, int>, int> edges;
  for (const Eigen::Vector3i& t : mesh.triangles)
    for (int k = 0; k < 3; ++k) ++edges[{t[k], t[(k + 1) % 3]}];
  return edges;
}

int BoundaryEdges(const Mesh& mesh) {
  const auto edges = DirectedEdges(mesh);
  int open = 0;
  for (const auto& [e, n] : edges) open += edges.count({e.second, e.first}) ? 0 : n;
  return open;
}

bool SameMesh(const Mesh& a, const Mesh& b) {
  return a.vertices == b.vertices && a.normals == b.normals && a.colours == b.colours && a.triangles == b.triangles;
}

const Sphere kBall{{0.013, -0.021, 0.007}, 0.3};  // off the voxel grid, across many 8 cm blocks

TEST(TsdfMeshTest, ClosedSphereIsWatertightAndOrientedOutwards) {
  TsdfVolume volume{TsdfOptions()};
  IntegrateSpheres({kBall}, kBall.centre, 1.0, 40, &volume);
  const Mesh mesh = ExtractMesh(volume, MeshOptions());
  ASSERT_GT(mesh.size(), 10000u);
  EXPECT_EQ(BoundaryEdges(mesh), 0);  // no holes and no seams at block borders
  const auto edges = DirectedEdges(mesh);
  for (const auto& [e, n] : edges) ASSERT_EQ(n, 1) << "edge used twice in one direction: orientation flips";
  EXPECT_EQ(CountComponents(mesh), 1);
  // Euler characteristic of a sphere: V - E + F = 2.
  EXPECT_EQ(static_cast<long>(mesh.vertices.size()) - static_cast<long>(edges.size() / 2) +
                static_cast<long>(mesh.triangles.size()), 2);
  double max_error = 0;
  for (size_t i = 0; i < mesh.vertices.size(); ++i) {
    const Eigen::Vector3d radial = mesh.vertices[i].cast<double>() - kBall.centre;
    max_error = std::max(max_error, std::abs(radial.norm() - kBall.radius));
    ASSERT_GT(mesh.normals[i].cast<double>().dot(radial.normalized()), 0.9);
  }
  EXPECT_LT(max_error, 0.003);
  for (const Eigen::Vector3i& t : mesh.triangles) {  // counter-clockwise seen from the free side
    const Eigen::Vector3f n = (mesh.vertices[t[1]] - mesh.vertices[t[0]]).cross(mesh.vertices[t[2]] - mesh.vertices[t[0]]);
    ASSERT_GE(n.cast<double>().dot(mesh.vertices[t[0]].cast<double>() - kBall.centre), 0);
  }
  ASSERT_EQ(mesh.colours.size(), mesh.vertices.size());
  EXPECT_EQ(mesh.colours[0], (Eigen::Matrix<uint8_t, 3, 1>(200, 120, 60)));  // BGR in, RGB out
}

TEST(TsdfMeshTest, CaseTableClosesEveryRandomField) {
  // A dense random field, positive on its border: the surface must be closed and consistently
  // oriented whatever cases occur (all 256 do), which checks the table's face rule.
  const int n = 16;
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> value(-1, 1);
  std::vector<double> f(n * n * n);
  for (int z = 0; z < n; ++z)
    for (int y = 0; y < n; ++y)
      for (int x = 0; x < n; ++x) {
        const bool border = x == 0 || y == 0 || z == 0 || x == n - 1 || y == n - 1 || z == n - 1;
        f[x + n * (y + n * z)] = border ? 1.0 : value(rng);
      }
  const mc::CaseTable table = mc::BuildCaseTable();
  ASSERT_EQ(table.first.size(), 257u);
  EXPECT_EQ(table.first[1] - table.first[0], 0);
  EXPECT_EQ(table.first[2] - table.first[1], 1);
  Mesh mesh;
  std::map<std::pair<int, int>, int> vertex_of_edge;  // (lower voxel, axis) -> vertex
  std::vector<bool> seen(256, false);
  for (int z = 0; z + 1 < n; ++z)
    for (int y = 0; y + 1 < n; ++y)
      for (int x = 0; x + 1 < n; ++x) {
        int mask = 0;
        for (int c = 0; c < 8; ++c) mask |= (f[(x + (c & 1)) + n * ((y + (c >> 1 & 1)) + n * (z + (c >> 2 & 1)))] < 0) << c;
        seen[mask] = true;
        for (int t = table.first[mask]; t < table.first[mask + 1]; ++t) {
          Eigen::Vector3i tri;
          for (int k = 0; k < 3; ++k) {
            const int e = table.edges[t][k], c = mc::EdgeCorner(e);
            const int voxel = (x + (c & 1)) + n * ((y + (c >> 1 & 1)) + n * (z + (c >> 2 & 1)));
            auto [it, added] = vertex_of_edge.emplace(std::make_pair(voxel, mc::EdgeAxis(e)), mesh.vertices.size());
            if (added) mesh.vertices.emplace_back(0, 0, 0);
            tri[k] = it->second;
          }
          mesh.triangles.push_back(tri);
        }
      }
  EXPECT_EQ(std::count(seen.begin(), seen.end(), true), 256);
  EXPECT_EQ(BoundaryEdges(mesh), 0);
  for (const auto& [e, count] : DirectedEdges(mesh)) ASSERT_EQ(count, 1);
}

// The projective distance (along pixel rays) is the Euclidean one stretched by 1 / cos(incidence),
// so away from the surface Sample over-estimates |sdf| by a factor of 1 to ~3 on a sphere seen from
// all sides; the zero crossing itself must be accurate.
TEST(TsdfTest, SampleMatchesSphereDistanceNearTheSurface) {
  TsdfVolume volume{TsdfOptions()};
  IntegrateSpheres({kBall}, kBall.centre, 1.0, 20, &volume);
  std::mt19937 rng(3);
  std::normal_distribution<double> g(0, 1);
  std::uniform_real_distribution<double> offset_of(-0.01, 0.01);
  std::vector<double> at_surface;
  for (int i = 0; i < 1000; ++i) {
    const Eigen::Vector3d dir = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
    const double offset = offset_of(rng);
    double sdf = 0, weight = 0, sdf0 = 0;
    ASSERT_TRUE(volume.Sample(kBall.centre + dir * (kBall.radius + offset), &sdf, &weight));
    ASSERT_TRUE(volume.Sample(kBall.centre + dir * kBall.radius, &sdf0, nullptr));
    EXPECT_GT(weight, 1);
    at_surface.push_back(std::abs(sdf0));
    if (std::abs(offset) < 0.003) continue;
    EXPECT_EQ(sdf > 0, offset > 0) << offset << " " << sdf;
    EXPECT_GT((sdf - sdf0) / offset, 1.0);
    EXPECT_LT((sdf - sdf0) / offset, 3.5);
  }
  const DistanceStats s = Summarise(at_surface);
  std::printf("Sample: |sdf| on the true surface mean %.2f mm, p95 %.2f mm\n", 1e3 * s.mean, 1e3 * s.p95);
  EXPECT_LT(s.mean, 0.002);
  EXPECT_LT(s.p95, 0.005);
  double sdf, weight;
  EXPECT_FALSE(volume.Sample(kBall.centre, &sdf, &weight));  // deep inside: never observed
}

TEST(TsdfMeshTest, SmallComponentsAreRemoved) {
  const Sphere blob{{0.45, 0.05, 0.0}, 0.03};
  TsdfVolume volume{TsdfOptions()};
  IntegrateSpheres({kBall, blob}, kBall.centre, 1.2, 40, &volume);
  const Mesh all = ExtractMesh(volume, MeshOptions());
  EXPECT_EQ(CountComponents(all), 2);
  MeshOptions options;
  options.min_component_triangles = 2000;
  const Mesh cleaned = ExtractMesh(volume, options);
  EXPECT_EQ(CountComponents(cleaned), 1);
  EXPECT_LT(cleaned.size(), all.size());
  EXPECT_EQ(BoundaryEdges(cleaned), 0);
  for (const Eigen::Vector3f& v : cleaned.vertices) ASSERT_LT(std::abs((v.cast<double>() - kBall.centre).norm() - kBall.radius), 0.01);
}

TEST(TsdfTest, EmptyVolumeGivesEmptyMesh) {
  TsdfVolume volume{TsdfOptions()};
  EXPECT_EQ(ExtractMesh(volume, MeshOptions()).size(), 0u);
  volume.Integrate(cv::Mat::zeros(240, 320, CV_32FC1), cv::Mat(), SmallCamera(), Eigen::Isometry3d::Identity());
  EXPECT_EQ(volume.blocks(), 0u);
  EXPECT_EQ(volume.voxels_observed(), 0u);
  const Mesh mesh = ExtractMesh(volume, MeshOptions());
  EXPECT_TRUE(mesh.vertices.empty() && mesh.triangles.empty());
  double sdf, weight;
  EXPECT_FALSE(volume.Sample(Eigen::Vector3d(0, 0, 1), &sdf, &weight));
  TsdfVolume copy{TsdfOptions()};
  std::string error;
  ASSERT_TRUE(TsdfVolume::Deserialize(volume.Serialize(), &copy, &error)) << error;
  EXPECT_EQ(copy.blocks(), 0u);
}

TEST(TsdfTest, OptionsAreChecked) {
  const auto throws_on = [](auto change, const std::string& key) {
    TsdfOptions o;
    change(o);
    try {
      o.Check();
    } catch (const OptionError& e) {
      return e.key() == key;
    }
    return false;
  };
  EXPECT_TRUE(throws_on([](TsdfOptions& o) { o.voxel_size = 0; }, "voxel_size"));
  EXPECT_TRUE(throws_on([](TsdfOptions& o) { o.max_depth = 0.05; }, "max_depth"));
  EXPECT_TRUE(throws_on([](TsdfOptions& o) { o.weighting = "linear"; }, "weighting"));
  EXPECT_TRUE(throws_on([](TsdfOptions& o) { o.block_size = 1; }, "block_size"));
  EXPECT_TRUE(throws_on([](TsdfOptions& o) { o.pixel_stride = 0; }, "pixel_stride"));
  MeshOptions m;
  m.min_component_triangles = -1;
  EXPECT_THROW(m.Check(), OptionError);
  EXPECT_THROW(TsdfVolume(TsdfOptions{0.01, 0.5}), OptionError);
  EXPECT_EQ(FieldNames([](OptionVisitor& v) { TsdfOptions().Describe(v); }).size(), 9u);
}

// ---- The synthetic room -------------------------------------------------------------------------

struct RoomFrame {
  Eigen::Isometry3d world_from_cam;
  cv::Mat bgr, exact, noisy;  // depth in m
};

constexpr int kRoomFrames = 80;  // over one lap of the loop

// The room of seed 1 and its frames (exact and noisy depth), rendered once per process.
struct Room {
  synth::SynthOptions options;
  synth::Scene scene = synth::Scene::Make(options.seed);
  std::vector<RoomFrame> frames;

  Room() {
    const synth::Trajectory trajectory(options);
    for (int i = 0; i < kRoomFrames; ++i) {
      RoomFrame f;
      f.world_from_cam = trajectory.WorldFromCam(i * trajectory.Duration() / kRoomFrames);
      cv::Mat cos;
      synth::RenderFrame(scene, options.Camera(), f.world_from_cam, &f.bgr, &f.exact, &cos);
      f.noisy = synth::ApplyDepthNoise(f.exact, cos, options, i);
      frames.push_back(std::move(f));
    }
  }
  TsdfVolume Fuse(bool noisy, const TsdfOptions& o, int count = kRoomFrames) const {
    TsdfVolume volume(o);
    for (int i = 0; i < count; ++i) {
      const RoomFrame& f = frames[i];
      volume.Integrate(noisy ? f.noisy : f.exact, f.bgr, options.Camera(), f.world_from_cam);
    }
    return volume;
  }
};

const Room& TheRoom() {
  static const Room room;
  return room;
}

// 80 frames stand for a 600-frame lap: each surface gets 80/600 of the evidence of the full session,
// so the mesh's min_weight is scaled alike (the default, 1, leaves the walls beyond ~1.8 m unmeshed
// here: each frame there weighs < 0.1). Salt-and-pepper outliers in free space leave small closed
// blobs; min_component_triangles removes them (in the pipeline the depth filter removes most first).
TEST(TsdfRoomTest, ChamferDistanceToTheTrueSurface) {
  const Room& room = TheRoom();
  const TsdfOptions o;
  MeshOptions mesh_options;
  mesh_options.min_weight = static_cast<double>(kRoomFrames) / room.options.frames;
  mesh_options.min_component_triangles = 100;
  for (bool noisy : {false, true}) {
    const TsdfVolume volume = room.Fuse(noisy, o);
    const Mesh mesh = ExtractMesh(volume, mesh_options);
    ASSERT_GT(mesh.size(), 100000u);
    std::vector<double> to_surface;
    for (const Eigen::Vector3f& v : mesh.vertices) to_surface.push_back(room.scene.DistanceToSurface(v.cast<double>()));
    // True surface samples: exact depth of every 10th frame back-projected (every 4th pixel).
    const TriangleGrid grid(mesh);
    const Intrinsics K = room.options.Camera();
    std::vector<double> to_mesh;
    for (int i = 5; i < kRoomFrames; i += 10) {
      const RoomFrame& f = room.frames[i];
      for (int v = 0; v < K.height; v += 4)
        for (int u = 0; u < K.width; u += 4) {
          const double z = f.exact.at<float>(v, u);
          if (z >= o.min_depth && z <= o.max_depth) to_mesh.push_back(grid.Distance(f.world_from_cam * K.Backproject(u, v, z)));
        }
    }
    const DistanceStats a = Summarise(to_surface), b = Summarise(to_mesh);
    std::printf("%s depth: %zu triangles; mesh->surface mean %.2f mm p95 %.2f mm; surface->mesh mean %.2f mm "
                "p95 %.2f mm (%zu samples)\n", noisy ? "noisy" : "exact", mesh.size(), 1e3 * a.mean, 1e3 * a.p95,
                1e3 * b.mean, 1e3 * b.p95, to_mesh.size());
    const std::string tag = noisy ? "noisy_" : "exact_";
    RecordProperty(tag + "mesh_to_surface_mean_mm", std::to_string(1e3 * a.mean));
    RecordProperty(tag + "surface_to_mesh_mean_mm", std::to_string(1e3 * b.mean));
    EXPECT_LE(a.mean, 0.01);
    EXPECT_LE(a.p95, 0.03);
    EXPECT_LE(b.mean, 0.01);
    EXPECT_LE(b.p95, 0.03);
  }
}

TEST(TsdfRoomTest, SameResultForOneAndTwoThreads) {
  const Room& room = TheRoom();
  const auto run = [&](int threads, std::string* blob, Mesh* mesh) {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, threads);
    const TsdfVolume volume = room.Fuse(true, TsdfOptions(), 12);
    *blob = volume.Serialize();
    *mesh = ExtractMesh(volume, MeshOptions());
  };
  std::string one, two;
  Mesh mesh_one, mesh_two;
  run(1, &one, &mesh_one);
  run(2, &two, &mesh_two);
  EXPECT_GT(mesh_one.size(), 1000u);
  EXPECT_TRUE(one == two) << "Serialize differs between 1 and 2 threads";
  EXPECT_TRUE(SameMesh(mesh_one, mesh_two)) << "ExtractMesh differs between 1 and 2 threads";
}

TEST(TsdfRoomTest, SerializeRoundTripAndDamagedBlobs) {
  const Room& room = TheRoom();
  TsdfOptions o;
  o.voxel_size = 0.02;
  const TsdfVolume volume = room.Fuse(true, o, 8);
  const std::string blob = volume.Serialize();
  TsdfVolume copy{TsdfOptions()};
  std::string error;
  ASSERT_TRUE(TsdfVolume::Deserialize(blob, &copy, &error)) << error;
  EXPECT_EQ(copy.Serialize(), blob);
  EXPECT_EQ(copy.blocks(), volume.blocks());
  EXPECT_EQ(copy.options().voxel_size, 0.02);
  EXPECT_TRUE(SameMesh(ExtractMesh(copy, MeshOptions()), ExtractMesh(volume, MeshOptions())));

  for (size_t cut : {size_t{0}, size_t{3}, size_t{40}, blob.size() / 2, blob.size() - 1}) {
    EXPECT_FALSE(TsdfVolume::Deserialize(std::string_view(blob).substr(0, cut), &copy, &error)) << cut;
    EXPECT_FALSE(error.empty());
  }
  std::string flipped = blob;
  flipped[flipped.size() / 3] ^= 0x10;
  EXPECT_FALSE(TsdfVolume::Deserialize(flipped, &copy, &error));
  EXPECT_NE(error.find("checksum"), std::string::npos) << error;
  std::string magic = blob;
  magic[0] = 'X';
  EXPECT_FALSE(TsdfVolume::Deserialize(magic, &copy, &error));
  EXPECT_EQ(copy.blocks(), volume.blocks());  // failures leave the output untouched
}

}  // namespace
}  // namespace recon
