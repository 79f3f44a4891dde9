#include "stages/export/export_stage.h"

#include <fmt/format.h>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_invoke.h>

#include <algorithm>
#include <chrono>
#include <memory>

#include "pipeline/core/compress.h"
#include "pipeline/core/fs.h"
#include "pipeline/stage/progress.h"
#include "pipeline/stage/cached_item.h"
#include "stages/export/ply_writer.h"
#include "stages/features/features_stage.h"

namespace recon {
namespace {

// Files of one artefact and its figures, as cached: computed bytes, or read from the cache entry
// (kept alive here, so that large files stay mapped and are written out without a copy).
struct Artefact {
  std::map<std::string, std::string> files;  // computed: output file name -> bytes
  std::shared_ptr<const CacheEntry> entry;   // loaded: the files are the entry's
  nlohmann::json meta = nlohmann::json::object();

  std::map<std::string, std::string_view> Files() const {
    std::map<std::string, std::string_view> out;
    for (const auto& [name, bytes] : files) out[name] = bytes;
    if (entry)
      for (const auto& f : entry->manifest().at("files")) {
        const std::string name = f.at("name").get<std::string>();
        out[name] = entry->File(name);
      }
    return out;
  }
};

void SaveArtefact(const Artefact& a, EntryWriter* w) {
  for (const auto& [name, bytes] : a.Files()) w->AddFile(name, bytes);
  w->SetMeta(a.meta);
}

Artefact LoadArtefact(const CacheEntry& e) {
  Artefact a;
  a.entry = std::make_shared<const CacheEntry>(e);
  a.meta = e.meta();
  return a;
}

std::string PoseText(const Eigen::Isometry3d& T) {
  std::string out;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) out += fmt::format("{:.17g};", T.matrix()(r, c));
  return out;
}

}  // namespace

// The colour image's pixels back-projected at `stride`, moved into the world and summed per voxel.
// The back-projection runs in parallel over rows; the sums are then added in pixel order, so that
// the result does not depend on the thread count.
void ExportStage::AddFramePoints(const cv::Mat& depth, const cv::Mat& bgr, const Intrinsics& K,
                                 const Eigen::Isometry3d& T, int stride, double voxel, double max_depth,
                                 CloudCells* cloud) {
  const double inv = 1.0 / voxel;
  const int rows = (depth.rows + stride - 1) / stride, cols = (depth.cols + stride - 1) / stride;
  cloud->samples.resize(static_cast<size_t>(rows) * cols);
  cloud->sample_colours.resize(cloud->samples.size());
  std::vector<int> count(rows, 0);
  tbb::parallel_for(tbb::blocked_range<int>(0, rows, 8), [&](const tbb::blocked_range<int>& range) {
    for (int r = range.begin(); r != range.end(); ++r) {
      const int v = r * stride;
      const size_t first = static_cast<size_t>(r) * cols;
      int n = 0;
      for (int u = 0; u < depth.cols; u += stride) {
        const float z = depth.at<float>(v, u);
        if (!(z > 0) || z > max_depth) continue;
        const Eigen::Vector3d p = T * K.Backproject(u, v, z);
        const int64_t x = static_cast<int64_t>(std::floor(p.x() * inv));
        const int64_t y = static_cast<int64_t>(std::floor(p.y() * inv));
        const int64_t w = static_cast<int64_t>(std::floor(p.z() * inv));
        // Cells in [-kCellRange, kCellRange) on every axis, so that packing them cannot wrap.
        const auto in_range = [](int64_t c) { return c >= -kCellRange && c < kCellRange; };
        if (!in_range(x) || !in_range(y) || !in_range(w)) continue;
        const uint64_t key = PackCell(x, y, w);
        cloud->samples[first + n] = {key, p};
        cloud->sample_colours[first + n] = bgr.at<cv::Vec3b>(v, u);
        ++n;
      }
      count[r] = n;
    }
  });
  // Neighbouring pixels mostly fall into the same voxel: the last one found is tried first.
  uint64_t last_key = kNoCell;
  size_t cell = 0;
  for (int r = 0; r < rows; ++r)
    for (size_t i = static_cast<size_t>(r) * cols, end = i + count[r]; i < end; ++i) {
      const auto& [key, p] = cloud->samples[i];
      if (key != last_key) {
        const int next = static_cast<int>(cloud->xyz_sum.size());
        cell = static_cast<size_t>(cloud->index.FindOrInsert(key, next));
        if (static_cast<int>(cell) == next) {
          cloud->xyz_sum.push_back(Eigen::Vector3d::Zero());
          cloud->rgbn_sum.push_back(Eigen::Vector4d::Zero());
        }
        last_key = key;
      }
      const cv::Vec3b c = cloud->sample_colours[i];
      cloud->xyz_sum[cell] += p;
      cloud->rgbn_sum[cell] += Eigen::Vector4d(c[2], c[1], c[0], 1.0);
    }
}

void ExportOptions::Describe(OptionVisitor& v) {
  v.Field("mesh", &mesh, Any().Doc("write mesh.glb and mesh.ply (TSDF fusion + marching cubes)"));
  v.Field("octomap", &octomap, Any().Doc("write map.bt, map.ot and occupancy.png/.yaml"));
  v.Field("cloud", &cloud, Any().Doc("write cloud.ply (fused coloured points)"));
  v.Field("frame_stride", &frame_stride, Range(1, 1e6).Doc("fuse every n-th frame of the trajectory"));
  v.Field("cloud_voxel", &cloud_voxel, Range(1e-3, 1).Doc("m, voxel of cloud.ply's downsampling"));
  v.Field("cloud_pixel_stride", &cloud_pixel_stride, Range(1, 64).Doc("px, back-project every n-th pixel into cloud.ply"));
}

void ExportOptions::Check() const { CheckSpecs(*this); }

ExportStage::ExportStage(RunContext* ctx, const ExportInputs& in, const ExportConfig& config)
    : ctx_(ctx), decode_(&in.decode), depth_(&in.depth), config_(config) {
  size_t k = 0;
  for (const auto& [index, pose] : in.trajectory)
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
  const ExportOptions& eo = config_.export_options;
  const StageKey tsdf_key = key_of("tsdf", CanonicalOf(config_.tsdf));
  // The surface (marching cubes, every component) depends on min_weight only; the mesh adds the
  // clean-up and the writers' options.
  KeyBuilder surface_kb(kName, kVersion);
  surface_kb.Value("artefact", "surface")
      .Value("min_weight", fmt::format("{:.17g}", config_.mesh.min_weight))
      .Input("tsdf", tsdf_key.digest);
  const StageKey surface_key = MakeKey(surface_kb);
  KeyBuilder mesh_kb(kName, kVersion);
  mesh_kb.Value("artefact", "mesh")
      .Options(CanonicalOf(config_.mesh) + "|" + CanonicalOf(config_.gltf))
      .Input("surface", surface_key.digest);
  const StageKey mesh_key = MakeKey(mesh_kb);
  const StageKey octomap_key = key_of("octomap", CanonicalOf(config_.octomap) + "|" + CanonicalOf(config_.occupancy));
  // The cloud uses one TSDF option, its depth range: only that enters its key.
  const StageKey cloud_key = key_of("cloud", CanonicalOf(eo) + fmt::format("|tsdf.max_depth={:.17g}", config_.tsdf.max_depth));

  // One pass over the frames builds every artefact that is not cached (each frame's depth and colour
  // loaded once, the builders fed side by side). Whether an entry is cached is judged from its
  // manifest here; GetOrCompute below verifies it, and an entry found damaged then is rebuilt alone.
  const bool forced = ctx_->Forced(kName);
  auto cached = [&](const StageKey& key) {
    std::error_code ec;
    return !forced && std::filesystem::exists(ctx_->cache().EntryDir(kName, key.digest) / "manifest.json", ec);
  };
  std::unique_ptr<TsdfVolume> volume;
  std::unique_ptr<OctoMapBuilder> octomap;
  std::unique_ptr<CloudCells> cloud;
  if (eo.mesh && !cached(mesh_key) && !cached(surface_key) && !cached(tsdf_key))
    volume = std::make_unique<TsdfVolume>(config_.tsdf);
  if (eo.octomap && !cached(octomap_key)) octomap = std::make_unique<OctoMapBuilder>(config_.octomap);
  if (eo.cloud && !cached(cloud_key)) cloud = std::make_unique<CloudCells>();
  if (volume || octomap || cloud) FuseFrames(K, volume.get(), octomap.get(), cloud.get());

  auto section_start = std::chrono::steady_clock::now();
  auto write = [&](const char* artefact, const Artefact& a, bool hit) {
    CreateDirectories(out_dir);
    for (const auto& [name, bytes] : a.Files()) {
      WriteFileAtomic(out_dir / name, bytes);
      outputs_[name] = name;
    }
    artefacts[artefact] = a.meta;
    artefacts[artefact]["cache"] = hit ? "hit" : "computed";
    // Wall time to load or finish the artefact and write its files (the shared pass over the frames
    // is reported as fuse_seconds).
    const auto now = std::chrono::steady_clock::now();
    artefacts[artefact]["seconds"] = std::chrono::duration<double>(now - section_start).count();
    section_start = now;
  };
  const double fuse_seconds = std::chrono::duration<double>(section_start - start).count();

  if (eo.mesh) {
    // Every key always, so that the stage's keys and digest do not depend on what the cache held.
    stats.Add(tsdf_key.digest, "tsdf");
    stats.Add(surface_key.digest, "surface");
    stats.Add(mesh_key.digest, "mesh");
    bool tsdf_hit = false, surface_hit = false, mesh_hit = false;
    bool tsdf_used = false, surface_used = false;
    const Artefact mesh = GetOrCompute<Artefact>(
        ctx_, kName, kVersion, mesh_key,
        [&]() {
          surface_used = true;
          using Surface = std::shared_ptr<const Mesh>;
          const Surface surface = GetOrCompute<Surface>(
              ctx_, kName, kVersion, surface_key,
              [&]() {
                // The volume is needed only when the surface is not cached.
                tsdf_used = true;
                // The volume itself is the item (no copy of the 10-100 MB blob through an Artefact):
                // the one just fused, or the cached one deserialised straight from its (mapped) file.
                using Volume = std::shared_ptr<const TsdfVolume>;
                const Volume v = GetOrCompute<Volume>(
                    ctx_, kName, kVersion, tsdf_key,
                    [&]() {
                      if (!volume) {  // the mesh or surface entry was damaged after all
                        volume = std::make_unique<TsdfVolume>(config_.tsdf);
                        FuseFrames(K, volume.get(), nullptr, nullptr);
                      }
                      return Volume(Volume(), volume.get());  // not owning: `volume` outlives it
                    },
                    [&](const Volume& vol, EntryWriter* w) {
                      // zstd: most of a volume's voxels are empty or truncated (0.4 of the size on
                      // fr3/teddy), in 4 MiB pieces on the run's threads (~30 ms on 2 cores there).
                      const auto parallel = [&](size_t n, const std::function<void(size_t)>& fn) {
                        ctx_->ParallelFor(n, fn);
                      };
                      w->AddFile("tsdf.bin.zst", CompressBytes(vol->Serialize(), parallel));
                      w->SetMeta({{"blocks", vol->blocks()}, {"voxels_observed", vol->voxels_observed()},
                                  {"frames", frames_.size()}});
                    },
                    [&](const CacheEntry& e) {
                      auto loaded = std::make_shared<TsdfVolume>(config_.tsdf);
                      std::string error, blob;
                      if (!DecompressBytes(e.File("tsdf.bin.zst"), &blob, &error) ||
                          !TsdfVolume::Deserialize(blob, loaded.get(), &error))
                        throw std::runtime_error("tsdf.bin.zst: " + error);
                      return Volume(std::move(loaded));
                    },
                    &stats, &tsdf_hit);
                return std::make_shared<const Mesh>(ExtractSurface(*v, config_.mesh));
              },
              [](const Surface& m, EntryWriter* w) {
                w->AddFile("surface.bin", EncodeMesh(*m));
                w->SetMeta({{"vertices", m->vertices.size()}, {"triangles", m->triangles.size()}});
              },
              [](const CacheEntry& e) {
                auto m = std::make_shared<Mesh>();
                std::string error;
                if (!DecodeMesh(e.File("surface.bin"), m.get(), &error)) throw std::runtime_error("surface.bin: " + error);
                return Surface(std::move(m));
              },
              &stats, &surface_hit);
          Mesh m = *surface;
          FinishMesh(config_.mesh, &m);
          Artefact a;
          // The two encodings side by side (each is single-threaded).
          std::string glb, ply;
          tbb::parallel_invoke([&] { glb = EncodeGlb(m, config_.gltf); }, [&] { ply = EncodeMeshPly(m); });
          a.files["mesh.glb"] = std::move(glb);
          a.files["mesh.ply"] = std::move(ply);
          a.meta = {{"vertices", m.vertices.size()}, {"triangles", m.triangles.size()}, {"up_axis", config_.gltf.up_axis}};
          return a;
        },
        SaveArtefact, LoadArtefact, &stats, &mesh_hit);
    volume.reset();
    write("mesh", mesh, mesh_hit);
    // A cached entry stands for what it was made from: counted as a hit, not looked up.
    if (surface_used) {
      artefacts["surface"] = {{"cache", surface_hit ? "hit" : "computed"}};
    } else {
      stats.Hit();
      artefacts["surface"] = {{"cache", "not needed"}};
    }
    if (tsdf_used) {
      artefacts["tsdf"] = {{"cache", tsdf_hit ? "hit" : "computed"}};
    } else {
      stats.Hit();
      artefacts["tsdf"] = {{"cache", "not needed"}};
    }
  }

  if (eo.octomap) {
    stats.Add(octomap_key.digest, "octomap");
    bool hit = false;
    const Artefact octo = GetOrCompute<Artefact>(
        ctx_, kName, kVersion, octomap_key,
        [&]() {
          if (!octomap) {
            octomap = std::make_unique<OctoMapBuilder>(config_.octomap);
            FuseFrames(K, nullptr, octomap.get(), nullptr);
          }
          Artefact a;
          a.files["map.bt"] = octomap->EncodeBt();
          a.files["map.ot"] = octomap->EncodeOt();
          const OccupancyGrid grid = MakeOccupancyGrid(*octomap, config_.occupancy);
          a.files["occupancy.png"] = EncodeOccupancyPng(grid);
          a.files["occupancy.yaml"] = OccupancyYaml("occupancy.png", grid.resolution,
                                                    Eigen::Vector3d(grid.origin.x(), grid.origin.y(), 0.0));
          const OctoMapStats st = octomap->Stats();
          a.meta = {{"nodes", st.nodes}, {"leaves", st.leaves}, {"occupied_leaves", st.occupied_leaves},
                    {"resolution", config_.octomap.resolution}, {"grid", {grid.width(), grid.height()}}};
          return a;
        },
        SaveArtefact, LoadArtefact, &stats, &hit);
    octomap.reset();
    write("octomap", octo, hit);
  }

  if (eo.cloud) {
    stats.Add(cloud_key.digest, "cloud");
    bool hit = false;
    const Artefact points = GetOrCompute<Artefact>(
        ctx_, kName, kVersion, cloud_key,
        [&]() {
          if (!cloud) {
            cloud = std::make_unique<CloudCells>();
            FuseFrames(K, nullptr, nullptr, cloud.get());
          }
          std::vector<Eigen::Vector3f> xyz;
          std::vector<Eigen::Matrix<uint8_t, 3, 1>> colours;
          xyz.reserve(cloud->xyz_sum.size());
          colours.reserve(cloud->xyz_sum.size());
          for (size_t k = 0; k < cloud->xyz_sum.size(); ++k) {
            const Eigen::Vector3d& sum = cloud->xyz_sum[k];
            const Eigen::Vector4d& rgbn = cloud->rgbn_sum[k];
            xyz.push_back((sum / rgbn.w()).cast<float>());
            const Eigen::Vector3d c = rgbn.head<3>() / rgbn.w();
            colours.push_back(c.array().round().cast<uint8_t>());
          }
          Artefact a;
          a.files["cloud.ply"] = EncodePly(xyz, colours, {});
          a.meta = {{"points", xyz.size()}};
          return a;
        },
        SaveArtefact, LoadArtefact, &stats, &hit);
    cloud.reset();
    write("cloud", points, hit);
  }
  stats.Finish(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
  StageStats& st = ctx_->Stats(kName);
  std::lock_guard<std::mutex> lock(ctx_->stats_mutex());
  st.summary = {{"frames", frames_.size()}, {"fuse_seconds", fuse_seconds}, {"artefacts", artefacts}};
}

void ExportStage::FuseFrames(const Intrinsics& K, TsdfVolume* volume, OctoMapBuilder* octomap, CloudCells* cloud) const {
  std::string what;
  for (const auto& [on, name] : {std::pair{volume != nullptr, "tsdf"}, std::pair{octomap != nullptr, "octomap"},
                                 std::pair{cloud != nullptr, "cloud"}})
    if (on) what += (what.empty() ? "" : "+") + std::string(name);
  Progress progress(&ctx_->log(), "export " + what, frames_.size());
  // Frames go through in chunks, four tasks side by side: the OctoMap (single-threaded) over the
  // chunk's frames, the TSDF (parallel inside) and the cloud over the same frames, and the loading of
  // the next chunk. Each builder still sees the frames in order, so the result is deterministic; one
  // join per chunk instead of per frame keeps both cores busy (per frame, the OctoMap's ray casting
  // and the TSDF took turns). Memory: two chunks of depth + colour.
  constexpr size_t kChunk = 8;
  struct Loaded {
    cv::Mat depth, colour;
    double seconds = 0;  // load + this frame's builder steps (thread time), for timings.json
  };
  using Clock = std::chrono::steady_clock;
  auto load = [&](size_t begin, std::vector<Loaded>* out) {
    const size_t end = std::min(frames_.size(), begin + kChunk);
    out->assign(end > begin ? end - begin : 0, Loaded{});
    for (size_t k = begin; k < end; ++k) {
      const auto t0 = Clock::now();
      Loaded& l = (*out)[k - begin];
      l.depth = depth_->Depth(frames_[k].index);
      l.colour = decode_->Colour(frames_[k].index);
      l.seconds = SecondsSince(t0);
    }
  };
  std::vector<Loaded> current, next;
  load(0, &current);
  for (size_t begin = 0; begin < frames_.size(); begin += kChunk) {
    std::vector<double> octomap_seconds(current.size(), 0.0), cloud_seconds(current.size(), 0.0);
    tbb::parallel_invoke(
        [&] {
          if (!octomap) return;
          for (size_t k = 0; k < current.size(); ++k) {
            const auto t0 = Clock::now();
            octomap->Insert(current[k].depth, current[k].colour, K, frames_[begin + k].world_from_cam);
            octomap_seconds[k] = SecondsSince(t0);
          }
        },
        [&] {
          if (!volume) return;
          for (size_t k = 0; k < current.size(); ++k) {
            const auto t0 = Clock::now();
            volume->Integrate(current[k].depth, current[k].colour, K, frames_[begin + k].world_from_cam);
            current[k].seconds += SecondsSince(t0);
          }
        },
        [&] {
          if (!cloud) return;
          for (size_t k = 0; k < current.size(); ++k) {
            const auto t0 = Clock::now();
            AddFramePoints(current[k].depth, current[k].colour, K, frames_[begin + k].world_from_cam,
                           config_.export_options.cloud_pixel_stride, config_.export_options.cloud_voxel,
                           config_.tsdf.max_depth, cloud);
            cloud_seconds[k] = SecondsSince(t0);
          }
        },
        [&] { load(begin + kChunk, &next); });
    for (size_t k = 0; k < current.size(); ++k) {
      ctx_->AddFrameSeconds(kName, frames_[begin + k].index, current[k].seconds + octomap_seconds[k] + cloud_seconds[k]);
      progress.Tick();
    }
    std::swap(current, next);
  }
}

}  // namespace recon
