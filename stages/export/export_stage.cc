#include "stages/export/export_stage.h"

#include <fmt/format.h>

#include <chrono>
#include <unordered_map>

#include "pipeline/core/fs.h"
#include "pipeline/run/progress.h"
#include "pipeline/run/cached_item.h"
#include "stages/export/ply_writer.h"
#include "stages/features/features_stage.h"

namespace recon {
namespace {

// Files of one artefact and its figures, as cached.
struct Artefact {
  std::map<std::string, std::string> files;  // output file name -> bytes
  nlohmann::json meta = nlohmann::json::object();
};

void SaveArtefact(const Artefact& a, EntryWriter* w) {
  for (const auto& [name, bytes] : a.files) w->AddFile(name, bytes);
  w->SetMeta(a.meta);
}

Artefact LoadArtefact(const CacheEntry& e) {
  Artefact a;
  for (const auto& f : e.manifest().at("files")) {
    const std::string name = f.at("name").get<std::string>();
    a.files[name] = e.File(name);
  }
  a.meta = e.meta();
  return a;
}

std::string PoseText(const Eigen::Isometry3d& T) {
  std::string out;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) out += fmt::format("{:.17g};", T.matrix()(r, c));
  return out;
}

// The colour image's pixels back-projected at `stride`, moved into the world and averaged per voxel.
void AddFramePoints(const cv::Mat& depth, const cv::Mat& bgr, const Intrinsics& K, const Eigen::Isometry3d& T,
                    int stride, double voxel, double max_depth,
                    std::unordered_map<uint64_t, std::pair<Eigen::Vector3d, Eigen::Vector4d>>* cells,
                    std::vector<uint64_t>* order) {
  const double inv = 1.0 / voxel;
  for (int v = 0; v < depth.rows; v += stride)
    for (int u = 0; u < depth.cols; u += stride) {
      const float z = depth.at<float>(v, u);
      if (!(z > 0) || z > max_depth) continue;
      const Eigen::Vector3d p = T * K.Backproject(u, v, z);
      const int64_t x = static_cast<int64_t>(std::floor(p.x() * inv)) + (1 << 20);
      const int64_t y = static_cast<int64_t>(std::floor(p.y() * inv)) + (1 << 20);
      const int64_t w = static_cast<int64_t>(std::floor(p.z() * inv)) + (1 << 20);
      if (x < 0 || y < 0 || w < 0 || x >= (1 << 21) || y >= (1 << 21) || w >= (1 << 21)) continue;
      const uint64_t key = (static_cast<uint64_t>(x) << 42) | (static_cast<uint64_t>(y) << 21) | static_cast<uint64_t>(w);
      const cv::Vec3b c = bgr.at<cv::Vec3b>(v, u);
      auto [it, inserted] = cells->try_emplace(key, Eigen::Vector3d::Zero(), Eigen::Vector4d::Zero());
      if (inserted) order->push_back(key);
      it->second.first += p;
      it->second.second += Eigen::Vector4d(c[2], c[1], c[0], 1.0);
    }
}

}  // namespace

void ExportOptions::Describe(OptionVisitor& v) {
  v.Field("mesh", &mesh, Any().Doc("write mesh.glb and mesh.ply (TSDF fusion + marching cubes)"));
  v.Field("octomap", &octomap, Any().Doc("write map.bt, map.ot and occupancy.png/.yaml"));
  v.Field("cloud", &cloud, Any().Doc("write cloud.ply (fused coloured points)"));
  v.Field("frame_stride", &frame_stride, Range(1, 1e6).Doc("fuse every n-th frame of the trajectory"));
  v.Field("cloud_voxel", &cloud_voxel, Range(1e-3, 1).Doc("m, voxel of cloud.ply's downsampling"));
  v.Field("cloud_pixel_stride", &cloud_pixel_stride, Range(1, 64).Doc("px, back-project every n-th pixel into cloud.ply"));
}

void ExportOptions::Check() const {}

ExportStage::ExportStage(RunContext* ctx, const DecodeStage& decode, const DepthFilterStage& depth,
                         std::map<size_t, StampedPose> trajectory, const ExportConfig& config)
    : ctx_(ctx), decode_(&decode), depth_(&depth), config_(config) {
  size_t k = 0;
  for (const auto& [index, pose] : trajectory)
    if (k++ % static_cast<size_t>(config.export_options.frame_stride) == 0)
      frames_.push_back({index, pose.world_from_cam});
}

std::string ExportStage::FramesText() const {
  std::string out = IntrinsicsKeyText(decode_->intrinsics()) + "|";
  for (const Frame& f : frames_)
    out += decode_->key(f.index).Hex() + depth_->key(f.index).Hex() + PoseText(f.world_from_cam) + "|";
  return out;
}

void ExportStage::Run(const std::filesystem::path& out_dir) {
  const auto start = std::chrono::steady_clock::now();
  SequentialStats stats(ctx_, kName, kVersion);
  const Intrinsics K = decode_->intrinsics();
  const Digest frames = HashString(FramesText());
  nlohmann::json artefacts = nlohmann::json::object();
  auto key_of = [&](const char* artefact, const std::string& options) {
    KeyBuilder kb(kName, kVersion);
    kb.Value("artefact", artefact).Options(options).Input("frames", frames);
    return MakeKey(kb);
  };
  auto section_start = std::chrono::steady_clock::now();
  auto write = [&](const char* artefact, const Artefact& a, bool hit) {
    CreateDirectories(out_dir);
    for (const auto& [name, bytes] : a.files) {
      WriteFileAtomic(out_dir / name, bytes);
      outputs_[name] = name;
    }
    artefacts[artefact] = a.meta;
    artefacts[artefact]["cache"] = hit ? "hit" : "computed";
    // Wall time to compute or load the artefact (the mesh's includes its volume's) and write its files.
    const auto now = std::chrono::steady_clock::now();
    artefacts[artefact]["seconds"] = std::chrono::duration<double>(now - section_start).count();
    section_start = now;
  };

  if (config_.export_options.mesh) {
    const StageKey tsdf_key = key_of("tsdf", CanonicalOf(config_.tsdf));
    KeyBuilder kb(kName, kVersion);
    kb.Value("artefact", "mesh").Options(CanonicalOf(config_.mesh) + "|" + CanonicalOf(config_.gltf)).Input("tsdf", tsdf_key.digest);
    const StageKey mesh_key = MakeKey(kb);
    // Both keys always, so that the stage's keys and digest do not depend on what the cache held.
    stats.Add(tsdf_key.digest, "tsdf");
    stats.Add(mesh_key.digest, "mesh");
    bool tsdf_hit = false, mesh_hit = false;
    bool tsdf_used = false;
    const Artefact mesh = GetOrCompute<Artefact>(
        ctx_, kName, kVersion, mesh_key,
        [&]() {
          // The volume is needed only when the mesh is not cached.
          tsdf_used = true;
          const Artefact tsdf = GetOrCompute<Artefact>(
              ctx_, kName, kVersion, tsdf_key,
              [&]() {
                TsdfVolume volume(config_.tsdf);
                Progress progress(&ctx_->log(), "export tsdf", frames_.size());
                for (const Frame& f : frames_) {
                  volume.Integrate(depth_->Depth(f.index), decode_->Colour(f.index), K, f.world_from_cam);
                  progress.Tick();
                }
                Artefact a;
                a.files["tsdf.bin"] = volume.Serialize();
                a.meta = {{"blocks", volume.blocks()}, {"voxels_observed", volume.voxels_observed()}, {"frames", frames_.size()}};
                return a;
              },
              SaveArtefact, LoadArtefact, &stats, &tsdf_hit);
          TsdfVolume volume(config_.tsdf);
          std::string error;
          if (!TsdfVolume::Deserialize(tsdf.files.at("tsdf.bin"), &volume, &error))
            throw std::runtime_error("tsdf.bin: " + error);
          const Mesh m = ExtractMesh(volume, config_.mesh);
          Artefact a;
          a.files["mesh.glb"] = EncodeGlb(m, config_.gltf);
          a.files["mesh.ply"] = EncodeMeshPly(m);
          a.meta = {{"vertices", m.vertices.size()}, {"triangles", m.triangles.size()}, {"up_axis", config_.gltf.up_axis}};
          return a;
        },
        SaveArtefact, LoadArtefact, &stats, &mesh_hit);
    write("mesh", mesh, mesh_hit);
    if (tsdf_used) artefacts["tsdf"] = {{"cache", tsdf_hit ? "hit" : "computed"}};
    else {
      // The cached mesh stands for its volume: counted as a hit, not looked up.
      stats.Hit();
      artefacts["tsdf"] = {{"cache", "not needed"}};
    }
  }

  section_start = std::chrono::steady_clock::now();
  if (config_.export_options.octomap) {
    const StageKey key = key_of("octomap", CanonicalOf(config_.octomap) + "|" + CanonicalOf(config_.occupancy));
    stats.Add(key.digest, "octomap");
    bool hit = false;
    const Artefact octo = GetOrCompute<Artefact>(
        ctx_, kName, kVersion, key,
        [&]() {
          OctoMapBuilder builder(config_.octomap);
          Progress progress(&ctx_->log(), "export octomap", frames_.size());
          for (const Frame& f : frames_) {
            builder.Insert(depth_->Depth(f.index), decode_->Colour(f.index), K, f.world_from_cam);
            progress.Tick();
          }
          Artefact a;
          a.files["map.bt"] = builder.EncodeBt();
          a.files["map.ot"] = builder.EncodeOt();
          const OccupancyGrid grid = MakeOccupancyGrid(builder, config_.occupancy);
          a.files["occupancy.png"] = EncodeOccupancyPng(grid);
          a.files["occupancy.yaml"] = OccupancyYaml("occupancy.png", grid.resolution,
                                                    Eigen::Vector3d(grid.origin.x(), grid.origin.y(), 0.0));
          const OctoMapStats s = builder.Stats();
          a.meta = {{"nodes", s.nodes}, {"leaves", s.leaves}, {"occupied_leaves", s.occupied_leaves},
                    {"resolution", config_.octomap.resolution}, {"grid", {grid.width(), grid.height()}}};
          return a;
        },
        SaveArtefact, LoadArtefact, &stats, &hit);
    write("octomap", octo, hit);
  }

  section_start = std::chrono::steady_clock::now();
  if (config_.export_options.cloud) {
    const StageKey key = key_of("cloud", CanonicalOf(config_.export_options) + "|" + CanonicalOf(config_.tsdf));
    stats.Add(key.digest, "cloud");
    bool hit = false;
    const Artefact cloud = GetOrCompute<Artefact>(
        ctx_, kName, kVersion, key,
        [&]() {
          std::unordered_map<uint64_t, std::pair<Eigen::Vector3d, Eigen::Vector4d>> cells;
          std::vector<uint64_t> order;  // first-seen order: deterministic, unlike the hash map's
          for (const Frame& f : frames_)
            AddFramePoints(depth_->Depth(f.index), decode_->Colour(f.index), K, f.world_from_cam,
                           config_.export_options.cloud_pixel_stride, config_.export_options.cloud_voxel,
                           config_.tsdf.max_depth, &cells, &order);
          std::vector<Eigen::Vector3f> points;
          std::vector<Eigen::Matrix<uint8_t, 3, 1>> colours;
          for (uint64_t k : order) {
            const auto& [sum, rgbn] = cells.at(k);
            points.push_back((sum / rgbn.w()).cast<float>());
            const Eigen::Vector3d c = rgbn.head<3>() / rgbn.w();
            colours.push_back(c.array().round().cast<uint8_t>());
          }
          Artefact a;
          a.files["cloud.ply"] = EncodePly(points, colours, {});
          a.meta = {{"points", points.size()}};
          return a;
        },
        SaveArtefact, LoadArtefact, &stats, &hit);
    write("cloud", cloud, hit);
  }
  stats.Finish(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
  StageStats& s = ctx_->Stats(kName);
  std::lock_guard<std::mutex> lock(ctx_->stats_mutex());
  s.summary = {{"frames", frames_.size()}, {"artefacts", artefacts}};
}

}  // namespace recon
