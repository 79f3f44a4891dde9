// The export writers against independent readers: the Khronos glTF-Validator and tinygltf for .glb,
// a small parser written here for PLY, the OctoMap library for .bt / .ot, and the exact geometry of
// the synthetic room for the occupancy of the map.
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <octomap/ColorOcTree.h>
#include <octomap/OcTree.h>
#include <tiny_gltf.h>

#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <map>
#include <memory>
#include <sstream>
#include <unordered_set>

#include "pipeline/core/fs.h"
#include "pipeline/synth/synth.h"
#include "stages/export/gltf_writer.h"
#include "stages/export/occupancy_grid.h"
#include "stages/export/octomap_writer.h"
#include "stages/export/ply_writer.h"
#include "tests/support/test_support.h"

namespace recon {
namespace {

// A UV sphere of radius 0.5 m around (1, 2, 3): normals radial, colours from the position.
Mesh SphereMesh(int rings = 8, int segments = 12) {
  Mesh m;
  const double kPi = 3.14159265358979323846;
  const Eigen::Vector3f centre(1, 2, 3);
  for (int r = 0; r <= rings; ++r)
    for (int s = 0; s < segments; ++s) {
      const double theta = kPi * r / rings, phi = 2 * kPi * s / segments;
      const Eigen::Vector3f n(static_cast<float>(std::sin(theta) * std::cos(phi)),
                              static_cast<float>(std::sin(theta) * std::sin(phi)), static_cast<float>(std::cos(theta)));
      m.vertices.push_back(centre + 0.5f * n);
      m.normals.push_back(n);
      m.colours.emplace_back(static_cast<uint8_t>(r * 30), static_cast<uint8_t>(s * 20), 200);
    }
  auto at = [&](int r, int s) { return r * segments + s % segments; };
  for (int r = 0; r < rings; ++r)
    for (int s = 0; s < segments; ++s) {
      if (r > 0) m.triangles.emplace_back(at(r, s), at(r + 1, s), at(r, s + 1));
      if (r < rings - 1) m.triangles.emplace_back(at(r, s + 1), at(r + 1, s), at(r + 1, s + 1));
    }
  return m;
}

// Runs tests/export/validator/validate.mjs on a file; fails the test when the tools are missing.
nlohmann::json Validate(const fs::path& file) {
  const fs::path dir = test::SourceDir() / "tests/export/validator";
  const std::string install = "install Node.js and the validator with scripts/install-node-tools";
  if (test::RunCommand({"node", "--version"}).exit_code != 0) {
    ADD_FAILURE() << "node not found: " << install;
    return {};
  }
  if (!fs::exists(dir / "node_modules/gltf-validator/package.json")) {
    ADD_FAILURE() << "gltf-validator missing in " << dir << ": " << install;
    return {};
  }
  const test::CommandResult r = test::RunCommand({"node", (dir / "validate.mjs").string(), file.string()});
  nlohmann::json report = nlohmann::json::parse(r.out, nullptr, /*allow_exceptions=*/false);
  if ((r.exit_code != 0 && r.exit_code != 1) || report.is_discarded()) {
    ADD_FAILURE() << "validate.mjs failed (exit " << r.exit_code << "): " << r.err;
    return {};
  }
  return report;
}

// Checks a validator report: no errors, no warnings; prints the counts and every message.
void ExpectClean(const nlohmann::json& report, const std::string& what) {
  ASSERT_TRUE(report.contains("issues")) << what;
  const auto& issues = report["issues"];
  std::printf("validator, %s: %d errors, %d warnings, %d infos, %d hints\n", what.c_str(),
              issues["numErrors"].get<int>(), issues["numWarnings"].get<int>(), issues["numInfos"].get<int>(),
              issues["numHints"].get<int>());
  for (const auto& m : issues["messages"]) std::printf("  %s\n", m.dump().c_str());
  EXPECT_EQ(issues["numErrors"].get<int>(), 0) << what;
  EXPECT_EQ(issues["numWarnings"].get<int>(), 0) << what;
}

tinygltf::Model LoadGlb(const std::string& bytes) {
  tinygltf::TinyGLTF loader;
  tinygltf::Model model;
  std::string err, warn;
  EXPECT_TRUE(loader.LoadBinaryFromMemory(&model, &err, &warn, reinterpret_cast<const unsigned char*>(bytes.data()),
                                          static_cast<unsigned>(bytes.size())))
      << err;
  EXPECT_EQ(warn, "");
  return model;
}

// Element i of an accessor whose components are T.
template <class T, int N>
Eigen::Matrix<T, N, 1> Element(const tinygltf::Model& model, int accessor, size_t i) {
  const tinygltf::Accessor& a = model.accessors.at(static_cast<size_t>(accessor));
  const tinygltf::BufferView& v = model.bufferViews.at(static_cast<size_t>(a.bufferView));
  const size_t stride = v.byteStride ? v.byteStride : sizeof(T) * N;
  Eigen::Matrix<T, N, 1> e;
  std::memcpy(e.data(), model.buffers[0].data.data() + v.byteOffset + a.byteOffset + i * stride, sizeof(T) * N);
  return e;
}

TEST(GltfWriter, ValidatorReportsNoErrorsOrWarnings) {
  test::TempDir dir("writers-gltf");
  const GltfOptions options;
  WriteGlb(dir / "sphere.glb", SphereMesh(), options);
  ExpectClean(Validate(dir / "sphere.glb"), "coloured sphere");

  Mesh bare = SphereMesh();  // positions and triangles only
  bare.normals.clear();
  bare.colours.clear();
  WriteGlb(dir / "bare.glb", bare, options);
  ExpectClean(Validate(dir / "bare.glb"), "sphere without normals and colours");

  Mesh points = SphereMesh();
  points.triangles.clear();
  WriteGlb(dir / "points.glb", points, options);
  ExpectClean(Validate(dir / "points.glb"), "points only");

  WriteGlb(dir / "empty.glb", Mesh(), options);
  ExpectClean(Validate(dir / "empty.glb"), "empty mesh");
}

TEST(GltfWriter, LoadsBackWithSameCountsAndBounds) {
  const Mesh mesh = SphereMesh();
  GltfOptions z_up;
  z_up.up_axis = "z";
  const tinygltf::Model model = LoadGlb(EncodeGlb(mesh, z_up));
  EXPECT_EQ(model.asset.generator, "recon");
  EXPECT_EQ(model.asset.version, "2.0");
  ASSERT_EQ(model.meshes.size(), 1u);
  ASSERT_EQ(model.nodes.size(), 1u);
  ASSERT_EQ(model.scenes.size(), 1u);
  const tinygltf::Primitive& prim = model.meshes[0].primitives.at(0);
  EXPECT_EQ(prim.mode, TINYGLTF_MODE_TRIANGLES);
  const tinygltf::Accessor& pos = model.accessors.at(static_cast<size_t>(prim.attributes.at("POSITION")));
  EXPECT_EQ(pos.count, mesh.vertices.size());
  EXPECT_EQ(model.accessors.at(static_cast<size_t>(prim.indices)).count, 3 * mesh.triangles.size());
  EXPECT_EQ(model.accessors.at(static_cast<size_t>(prim.attributes.at("NORMAL"))).count, mesh.vertices.size());
  EXPECT_EQ(model.accessors.at(static_cast<size_t>(prim.attributes.at("COLOR_0"))).count, mesh.vertices.size());

  // Bounds in glTF's frame (up_axis "z": (x, y, z) -> (x, z, -y)), exactly those of the float data.
  const Eigen::Matrix3f r = GltfFromWorld("z").cast<float>();
  Eigen::Vector3f lo = Eigen::Vector3f::Constant(1e30f), hi = -lo;
  for (const Eigen::Vector3f& v : mesh.vertices) {
    lo = lo.cwiseMin(r * v);
    hi = hi.cwiseMax(r * v);
  }
  ASSERT_EQ(pos.minValues.size(), 3u);
  ASSERT_EQ(pos.maxValues.size(), 3u);
  for (int k = 0; k < 3; ++k) {
    EXPECT_EQ(static_cast<float>(pos.minValues[static_cast<size_t>(k)]), lo[k]);
    EXPECT_EQ(static_cast<float>(pos.maxValues[static_cast<size_t>(k)]), hi[k]);
  }
  // Indices, normals and colours survive: triangle 5, normal 7 (unit, rotated), colour 9 (sRGB -> linear).
  const Eigen::Matrix<uint32_t, 3, 1> t{Element<uint32_t, 1>(model, prim.indices, 15)[0],
                                        Element<uint32_t, 1>(model, prim.indices, 16)[0],
                                        Element<uint32_t, 1>(model, prim.indices, 17)[0]};
  EXPECT_EQ(t.cast<int>(), mesh.triangles[5]);
  EXPECT_LT((Element<float, 3>(model, prim.attributes.at("NORMAL"), 7) - r * mesh.normals[7]).norm(), 1e-6);
  const auto c = Element<uint16_t, 4>(model, prim.attributes.at("COLOR_0"), 9);
  const double srgb = mesh.colours[9][2] / 255.0, linear = std::pow((srgb + 0.055) / 1.055, 2.4);
  EXPECT_NEAR(c[2] / 65535.0, linear, 1e-4);
  EXPECT_EQ(c[3], 65535);
}

TEST(GltfWriter, UpAxisRotationsAreTheDocumentedOnes) {
  Mesh m;
  m.vertices = {{1, 2, 3}, {0, 0, 0}, {1, 0, 0}};
  m.triangles = {{0, 1, 2}};
  const std::pair<const char*, Eigen::Vector3f> cases[] = {{"z", {1, 3, -2}}, {"-y", {1, -2, -3}}, {"y", {1, 2, 3}}};
  for (const auto& [axis, expected] : cases) {
    GltfOptions options;
    options.up_axis = axis;
    const tinygltf::Model model = LoadGlb(EncodeGlb(m, options));
    const int pos = model.meshes.at(0).primitives.at(0).attributes.at("POSITION");
    EXPECT_EQ((Element<float, 3>(model, pos, 0)), expected) << axis;
    EXPECT_NEAR(GltfFromWorld(axis).determinant(), 1.0, 1e-12) << axis;  // a rotation, not a mirror
  }
}

TEST(GltfWriter, DeterministicAndRejectsBadInput) {
  EXPECT_EQ(EncodeGlb(SphereMesh(), GltfOptions()), EncodeGlb(SphereMesh(), GltfOptions()));
  Mesh bad = SphereMesh();
  bad.triangles.emplace_back(0, 1, static_cast<int>(bad.vertices.size()));
  EXPECT_THROW(EncodeGlb(bad, GltfOptions()), std::invalid_argument);
  bad = SphereMesh();
  bad.normals.pop_back();
  EXPECT_THROW(EncodeGlb(bad, GltfOptions()), std::invalid_argument);
  GltfOptions options;
  options.up_axis = "x";
  EXPECT_THROW(EncodeGlb(SphereMesh(), options), OptionError);
}

// A parsed PLY file: vertex properties by name (as doubles), faces.
struct Ply {
  std::vector<std::string> header;
  std::vector<std::string> vertex_props;
  std::vector<std::vector<double>> vertices;
  std::vector<std::vector<int>> faces;
};

Ply ParsePly(const std::string& bytes) {
  Ply ply;
  const size_t end = bytes.find("end_header\n");
  EXPECT_NE(end, std::string::npos);
  std::istringstream head(bytes.substr(0, end + 11));
  size_t n_vertices = 0, n_faces = 0;
  std::vector<std::string> types;
  std::string element;
  for (std::string line; std::getline(head, line);) {
    ply.header.push_back(line);
    std::istringstream words(line);
    std::string w, type, name;
    words >> w;
    if (w == "element") {
      size_t count = 0;
      words >> element >> count;
      (element == "vertex" ? n_vertices : n_faces) = count;
    } else if (w == "property" && element == "vertex") {
      words >> type >> name;
      types.push_back(type);
      ply.vertex_props.push_back(name);
    }
  }
  const char* p = bytes.data() + end + 11;
  for (size_t i = 0; i < n_vertices; ++i) {
    std::vector<double> v;
    for (const std::string& type : types) {
      if (type == "float") {
        float f;
        std::memcpy(&f, p, 4);
        v.push_back(f);
        p += 4;
      } else {
        EXPECT_EQ(type, "uchar");
        v.push_back(static_cast<uint8_t>(*p++));
      }
    }
    ply.vertices.push_back(v);
  }
  for (size_t i = 0; i < n_faces; ++i) {
    std::vector<int> f(static_cast<uint8_t>(*p++));
    for (int& index : f) {
      std::memcpy(&index, p, 4);
      p += 4;
    }
    ply.faces.push_back(f);
  }
  EXPECT_EQ(p, bytes.data() + bytes.size()) << "bytes left after the body";
  return ply;
}

TEST(PlyWriter, PointCloudParsesBack) {
  const std::vector<Eigen::Vector3f> points = {{0.5f, -1.25f, 3}, {1e-3f, 2, -7.5f}};
  const std::vector<Eigen::Matrix<uint8_t, 3, 1>> colours = {{255, 0, 7}, {1, 128, 254}};
  const std::vector<Eigen::Vector3f> normals = {{0, 0, 1}, {0.6f, 0.8f, 0}};
  const Ply ply = ParsePly(EncodePly(points, colours, normals));
  EXPECT_EQ(ply.header.at(0), "ply");
  EXPECT_EQ(ply.header.at(1), "format binary_little_endian 1.0");
  EXPECT_EQ(ply.vertex_props, (std::vector<std::string>{"x", "y", "z", "nx", "ny", "nz", "red", "green", "blue"}));
  ASSERT_EQ(ply.vertices.size(), 2u);
  for (size_t i = 0; i < 2; ++i)
    for (int k = 0; k < 3; ++k) {
      EXPECT_EQ(ply.vertices[i][static_cast<size_t>(k)], points[i][k]);
      EXPECT_EQ(ply.vertices[i][static_cast<size_t>(3 + k)], normals[i][k]);
      EXPECT_EQ(ply.vertices[i][static_cast<size_t>(6 + k)], colours[i][k]);
    }
  const Ply bare = ParsePly(EncodePly(points, {}, {}));
  EXPECT_EQ(bare.vertex_props, (std::vector<std::string>{"x", "y", "z"}));
  EXPECT_THROW(EncodePly(points, {colours[0]}, {}), std::invalid_argument);
}

TEST(PlyWriter, MeshFacesParseBack) {
  const Mesh mesh = SphereMesh(4, 6);
  const Ply ply = ParsePly(EncodeMeshPly(mesh));
  EXPECT_EQ(ply.vertices.size(), mesh.vertices.size());
  ASSERT_EQ(ply.faces.size(), mesh.triangles.size());
  for (size_t t = 0; t < mesh.triangles.size(); ++t)
    EXPECT_EQ(ply.faces[t], (std::vector<int>{mesh.triangles[t][0], mesh.triangles[t][1], mesh.triangles[t][2]}));
  EXPECT_EQ(ply.vertices[3][8], mesh.colours[3][2]);
  EXPECT_NE(std::find(ply.header.begin(), ply.header.end(), "property list uchar int vertex_indices"),
            ply.header.end());
}

// The synthetic room mapped from ground-truth poses. The map frame is the world shifted by kShift so
// that no wall, floor or ceiling of the room (all at multiples of 5 cm) lies on a voxel boundary,
// where the side its points fall on would be decided by rounding.
const Eigen::Vector3d kShift(0.0123, 0.0171, 0.0219);

struct RoomMap {
  synth::Scene scene = synth::Scene::Make(3);
  OctoMapBuilder map{OctoMapOptions()};
};

// Inserts `frames` frames evenly spread over one lap of the default trajectory (exact depth).
void InsertRoomFrames(int frames, RoomMap* room) {
  synth::SynthOptions opts;
  const synth::Trajectory trajectory(opts);
  const Intrinsics K = opts.Camera();
  for (int i = 0; i < frames; ++i) {
    const Eigen::Isometry3d world_from_cam = trajectory.WorldFromCam(trajectory.Duration() * i / frames);
    cv::Mat bgr, depth;
    synth::RenderFrame(room->scene, K, world_from_cam, &bgr, &depth);
    room->map.Insert(depth, bgr, K, Eigen::Translation3d(kShift) * world_from_cam);
  }
}

RoomMap BuildRoom(int frames) {
  RoomMap room;
  InsertRoomFrames(frames, &room);
  return room;
}

// One lap of 60 frames, built once for the tests that only read it.
const RoomMap& Room() {
  static const RoomMap room = BuildRoom(60);
  return room;
}

// Finest-level cell of a point, packed into one integer.
int64_t CellKey(const Eigen::Vector3d& p, double res) {
  const auto c = [&](double v) { return static_cast<int64_t>(std::floor(v / res)) + (1 << 20); };
  return (c(p.x()) << 42) | (c(p.y()) << 21) | c(p.z());
}

// Calls `f` with the centre of every finest-level cell of a leaf (pruned leaves hold 8^k).
template <class F>
void ForEachCell(const Eigen::Vector3d& centre, double size, double res, F f) {
  const int n = static_cast<int>(std::lround(size / res));
  const Eigen::Vector3d corner = centre - Eigen::Vector3d::Constant(size / 2);
  for (int i = 0; i < n * n * n; ++i) f(corner + res * Eigen::Vector3d(i % n + 0.5, (i / n) % n + 0.5, i / (n * n) + 0.5));
}

// The builder (lazy updates, its own key sets) against OctoMap used the plain way: the same rays
// through OcTree::insertPointCloud, non-lazy. Every finest-level cell must have the same state.
TEST(OctoMapWriter, SameCellsAsOctoMapsOwnInsertion) {
  const RoomMap& room = Room();
  const OctoMapOptions o;
  octomap::OcTree reference(o.resolution);
  reference.setProbHit(o.prob_hit);
  reference.setProbMiss(o.prob_miss);
  reference.setClampingThresMin(o.clamp_min);
  reference.setClampingThresMax(o.clamp_max);
  reference.setOccupancyThres(o.occupancy_threshold);
  synth::SynthOptions opts;
  const synth::Trajectory trajectory(opts);
  const Intrinsics K = opts.Camera();
  const int frames = 60;  // as Room()
  for (int i = 0; i < frames; ++i) {
    const Eigen::Isometry3d world_from_cam = trajectory.WorldFromCam(trajectory.Duration() * i / frames);
    cv::Mat bgr, depth;
    synth::RenderFrame(room.scene, K, world_from_cam, &bgr, &depth);
    const Eigen::Isometry3d map_from_cam = Eigen::Translation3d(kShift) * world_from_cam;
    octomap::Pointcloud cloud;
    for (int v = o.pixel_stride / 2; v < K.height; v += o.pixel_stride)
      for (int u = o.pixel_stride / 2; u < K.width; u += o.pixel_stride) {
        const float z = depth.at<float>(v, u);
        if (!(z > 0) || !std::isfinite(z)) continue;
        const Eigen::Vector3d p = map_from_cam * Eigen::Vector3d((u - K.cx) / K.fx * z, (v - K.cy) / K.fy * z, z);
        cloud.push_back(static_cast<float>(p.x()), static_cast<float>(p.y()), static_cast<float>(p.z()));
      }
    const Eigen::Vector3d c = map_from_cam.translation();
    reference.insertPointCloud(cloud, octomap::point3d(static_cast<float>(c.x()), static_cast<float>(c.y()),
                                                       static_cast<float>(c.z())),
                               o.max_range, /*lazy_eval=*/false, /*discretize=*/false);
  }
  reference.prune();
  std::map<int64_t, bool> expected, actual;  // finest cell -> occupied
  const double res = o.resolution;
  for (auto it = reference.begin_leafs(), end = reference.end_leafs(); it != end; ++it) {
    const octomap::point3d centre = it.getCoordinate();
    const bool occupied = reference.isNodeOccupied(*it);
    ForEachCell(Eigen::Vector3d(centre.x(), centre.y(), centre.z()), it.getSize(), res,
                [&](const Eigen::Vector3d& cell) { expected[CellKey(cell, res)] = occupied; });
  }
  room.map.ForEachLeaf([&](const OctoLeaf& leaf) {
    ForEachCell(leaf.centre, leaf.size, res, [&](const Eigen::Vector3d& cell) { actual[CellKey(cell, res)] = leaf.occupied; });
  });
  ASSERT_GT(expected.size(), 10000u);
  size_t differ = 0;
  for (const auto& [cell, occupied] : expected) {
    const auto found = actual.find(cell);
    if (found == actual.end() || found->second != occupied) ++differ;
  }
  EXPECT_EQ(actual.size(), expected.size());
  EXPECT_EQ(differ, 0u) << "of " << expected.size() << " cells";
  EXPECT_EQ(room.map.Stats().leaves, reference.getNumLeafNodes());
}

TEST(OctoMapWriter, BtAndOtReadBackWithOctoMap) {
  const OctoMapBuilder& map = Room().map;
  test::TempDir dir("writers-octomap");
  size_t bt_nodes = 0, ot_nodes = 0;
  WriteFileAtomic(dir / "map.bt", map.EncodeBt(&bt_nodes));
  WriteFileAtomic(dir / "map.ot", map.EncodeOt(&ot_nodes));
  const OctoMapStats stats = map.Stats();
  std::printf("octomap: %d frames, %zu rays, %zu nodes (%zu leaves, %zu occupied); .bt %zu nodes, .ot %zu nodes\n",
              stats.frames, stats.rays, stats.nodes, stats.leaves, stats.occupied_leaves, bt_nodes, ot_nodes);
  EXPECT_EQ(ot_nodes, stats.nodes);
  EXPECT_LE(bt_nodes, stats.nodes);  // the ML tree prunes further

  octomap::OcTree bt((dir / "map.bt").string());
  EXPECT_EQ(bt.size(), bt_nodes);
  EXPECT_DOUBLE_EQ(bt.getResolution(), 0.05);
  // The .bt holds exactly the occupied voxels of the map.
  std::unordered_set<int64_t> occupied;
  for (const Eigen::Vector3d& c : map.OccupiedVoxelCentres()) occupied.insert(CellKey(c, 0.05));
  size_t bt_occupied = 0, bt_unexpected = 0;
  for (auto it = bt.begin_leafs(), end = bt.end_leafs(); it != end; ++it)
    if (bt.isNodeOccupied(*it))
      ForEachCell(Eigen::Vector3d(it.getX(), it.getY(), it.getZ()), it.getSize(), 0.05, [&](const Eigen::Vector3d& c) {
        ++bt_occupied;
        bt_unexpected += occupied.count(CellKey(c, 0.05)) ? 0 : 1;
      });
  EXPECT_EQ(bt_occupied, occupied.size());
  EXPECT_EQ(bt_unexpected, 0u);

  std::unique_ptr<octomap::AbstractOcTree> read(octomap::AbstractOcTree::read((dir / "map.ot").string()));
  auto* ot = dynamic_cast<octomap::ColorOcTree*>(read.get());
  ASSERT_NE(ot, nullptr);
  EXPECT_EQ(ot->size(), ot_nodes);
  size_t coloured = 0, ot_occupied = 0;
  for (auto it = ot->begin_leafs(), end = ot->end_leafs(); it != end; ++it)
    if (ot->isNodeOccupied(*it)) {
      ++ot_occupied;
      coloured += it->isColorSet() ? 1 : 0;
    }
  EXPECT_EQ(ot_occupied, stats.occupied_leaves);
  EXPECT_GT(coloured, ot_occupied * 99 / 100);  // every occupied voxel held an endpoint once
}

TEST(OctoMapWriter, OccupiedVoxelsMatchTheTrueSurface) {
  // Truth: the cells the room's surfaces pass through, among the cells the map knows (observed free
  // or occupied; a never-seen cell is neither a hit nor a miss). A cell contains surface when the
  // distance from its centre to the surface is at most res/2 (the nearest surface point lies in the
  // cell's inscribed ball); at more than res*sqrt(3)/2 it cannot; in between its 4^3 sub-cells
  // decide the same way (a sub-cell centre within res/8 of the surface).
  const RoomMap& room = Room();
  const double res = room.map.options().resolution;
  auto surface = [&](const Eigen::Vector3d& centre) {
    const double d = room.scene.DistanceToSurface(centre - kShift);
    if (d <= res / 2) return true;
    if (d > res * std::sqrt(3.0) / 2) return false;
    for (int i = 0; i < 64; ++i) {
      const Eigen::Vector3d sub = centre + res / 4 * Eigen::Vector3d(i % 4 - 1.5, (i / 4) % 4 - 1.5, i / 16 - 1.5);
      if (room.scene.DistanceToSurface(sub - kShift) <= res / 8) return true;
    }
    return false;
  };
  size_t truth = 0, occupied = 0, both = 0;
  room.map.ForEachLeaf([&](const OctoLeaf& leaf) {
    ForEachCell(leaf.centre, leaf.size, res, [&](const Eigen::Vector3d& c) {
      const bool s = surface(c);
      truth += s ? 1 : 0;
      occupied += leaf.occupied ? 1 : 0;
      both += s && leaf.occupied ? 1 : 0;
    });
  });
  const double iou = static_cast<double>(both) / static_cast<double>(truth + occupied - both);
  std::printf("octomap vs truth at 5 cm: %zu true surface cells, %zu occupied, %zu both: IoU %.3f, precision %.3f, "
              "recall %.3f\n",
              truth, occupied, both, iou, double(both) / double(occupied), double(both) / double(truth));
  EXPECT_GE(iou, 0.8);
}

TEST(OctoMapWriter, DeterministicOutput) {
  const RoomMap a = BuildRoom(6), b = BuildRoom(6);
  EXPECT_EQ(a.map.EncodeBt(), b.map.EncodeBt());
  EXPECT_EQ(a.map.EncodeOt(), b.map.EncodeOt());
  EXPECT_EQ(a.map.EncodeOt(), a.map.EncodeOt());  // refreshing the colours changes nothing
}

TEST(OccupancyGrid, RoomSliceHasWallsWhereTheRoomHasThem) {
  // The slice lies above every piece of furniture (at most 1.5 m high), so only walls are occupied in
  // it, and below the highest wall points the camera sees (it looks ~17 degrees down from 1.4 m).
  OccupancyGridOptions options;
  options.up_axis = "z";  // the synthetic room's frame
  options.z_min = 1.55;
  options.z_max = 1.75;
  const RoomMap& room = Room();
  const OccupancyGrid grid = MakeOccupancyGrid(room.map, options);
  // The room spans x in [-2.5, 2.5], y in [-2, 2], shifted by kShift: cells -50..50 and -40..40.
  EXPECT_DOUBLE_EQ(grid.resolution, 0.05);
  EXPECT_NEAR(grid.origin.x(), -2.5, 1e-9);
  EXPECT_NEAR(grid.origin.y(), -2.0, 1e-9);
  ASSERT_EQ(grid.width(), 101);
  ASSERT_EQ(grid.height(), 81);
  auto cell = [&](double x, double y) {
    const int col = static_cast<int>(std::floor((x - grid.origin.x()) / grid.resolution));
    const int row = grid.height() - 1 - static_cast<int>(std::floor((y - grid.origin.y()) / grid.resolution));
    return grid.cells.at<int8_t>(row, col);
  };
  EXPECT_EQ(cell(2.5 + kShift.x(), kShift.y()), kCellOccupied);   // the +x wall at y = 0
  EXPECT_EQ(cell(-2.5 + kShift.x(), kShift.y()), kCellOccupied);  // the -x wall at y = 0
  EXPECT_EQ(cell(2.3 + kShift.x(), kShift.y()), kCellFree);       // in front of it, seen through

  // Against the definition, recomputed here from the finest-level cells of the map: a cell is
  // occupied if an occupied voxel with its centre in the slice is in its column, else free if a free one is.
  cv::Mat expected(grid.cells.size(), CV_8SC1, cv::Scalar(kCellUnknown));
  room.map.ForEachLeaf([&](const OctoLeaf& leaf) {
    ForEachCell(leaf.centre, leaf.size, grid.resolution, [&](const Eigen::Vector3d& c) {
      if (c.z() < options.z_min || c.z() > options.z_max) return;
      int8_t& e = expected.at<int8_t>(grid.height() - 1 - static_cast<int>(std::floor((c.y() + 2.0) / 0.05)),
                                      static_cast<int>(std::floor((c.x() + 2.5) / 0.05)));
      if (e != kCellOccupied) e = leaf.occupied ? kCellOccupied : kCellFree;
    });
  });
  EXPECT_EQ(cv::countNonZero(grid.cells != expected), 0);

  // Against the room: occupied cells are wall cells, and wall cells are hardly ever free (a wall cell
  // is mostly air: rays grazing the wall may clear it where the wall itself is not seen in the slice).
  int occupied = 0, on_walls = 0, free_walls = 0, free = 0;
  for (int r = 0; r < grid.height(); ++r)
    for (int c = 0; c < grid.width(); ++c) {
      const int8_t v = grid.cells.at<int8_t>(r, c);
      const bool wall = r == 0 || c == 0 || r == grid.height() - 1 || c == grid.width() - 1;
      occupied += v == kCellOccupied;
      on_walls += v == kCellOccupied && wall;
      free_walls += v == kCellFree && wall;
      free += v == kCellFree;
    }
  std::printf("occupancy grid %dx%d: %d occupied (%d on the %d wall cells, %d of which free), %d free\n",
              grid.width(), grid.height(), occupied, on_walls, 2 * (101 + 81) - 4, free_walls, free);
  EXPECT_EQ(on_walls, occupied);
  EXPECT_LE(free_walls, (2 * (101 + 81) - 4) / 100);
  EXPECT_GT(on_walls, (2 * (101 + 81) - 4) / 2);

  test::TempDir dir("writers-grid");
  WriteFileAtomic(dir / "occupancy.png", EncodeOccupancyPng(grid));
  const cv::Mat image = cv::imread((dir / "occupancy.png").string(), cv::IMREAD_UNCHANGED);
  ASSERT_EQ(image.type(), CV_8UC1);
  ASSERT_EQ(image.size(), grid.cells.size());
  for (int r = 0; r < image.rows; ++r)
    for (int c = 0; c < image.cols; ++c) {
      const int8_t v = grid.cells.at<int8_t>(r, c);
      ASSERT_EQ(image.at<uint8_t>(r, c), v == kCellOccupied ? 0 : v == kCellFree ? 254 : 205);
    }
  EXPECT_EQ(OccupancyYaml("occupancy.png", grid.resolution, {grid.origin.x(), grid.origin.y(), 0}),
            "image: \"occupancy.png\"\nmode: trinary\nresolution: 0.05\norigin: [-2.5, -2, 0]\nnegate: 0\n"
            "occupied_thresh: 0.65\nfree_thresh: 0.196\n");
}

TEST(OccupancyGrid, EmptyMapGivesOneUnknownCell) {
  const OctoMapBuilder empty{OctoMapOptions()};
  const OccupancyGrid grid = MakeOccupancyGrid(empty, OccupancyGridOptions());
  ASSERT_EQ(grid.cells.size(), cv::Size(1, 1));
  EXPECT_EQ(grid.cells.at<int8_t>(0, 0), kCellUnknown);
  EXPECT_FALSE(EncodeOccupancyPng(grid).empty());
  size_t nodes = 1;
  std::istringstream bt(empty.EncodeBt(&nodes));
  octomap::OcTree read(0.05);
  EXPECT_TRUE(read.readBinary(bt));
  EXPECT_EQ(nodes, 0u);
  EXPECT_EQ(read.size(), 0u);
}

TEST(OccupancyGrid, MapFrameHasTheUpAxisAsZ) {
  EXPECT_TRUE(MapFromWorld("z").isIdentity());
  EXPECT_EQ(MapFromWorld("-y") * Eigen::Vector3d(1, 2, 3), Eigen::Vector3d(1, 3, -2));
  EXPECT_EQ(MapFromWorld("y") * Eigen::Vector3d(1, 2, 3), Eigen::Vector3d(1, -3, 2));
  EXPECT_EQ(MapFromWorld("-y") * Eigen::Vector3d(0, -1, 0), Eigen::Vector3d(0, 0, 1));  // world up -> map +z
}

}  // namespace
}  // namespace recon
