// The export stage: the maps a user opens elsewhere, each a separately cached artefact so that
// changing one artefact's options recomputes only that artefact:
//   tsdf      the fused volume (voxel blocks)               <- depth, colour, poses, tsdf options
//   mesh      mesh.glb (+ mesh.ply) by marching cubes       <- tsdf, mesh and gltf options
//   octomap   map.bt, map.ot, occupancy.png/.yaml           <- depth, colour, poses, octomap + occupancy options
//   cloud     cloud.ply, the fused coloured points          <- depth, colour, poses, export options
#pragma once

#include <map>
#include <string>
#include <vector>

#include "pipeline/config/options.h"
#include "pipeline/core/cell_table.h"
#include "pipeline/core/camera.h"
#include "pipeline/stage/context.h"
#include "stages/decode/decode_stage.h"
#include "stages/depth_filter/depth_filter_stage.h"
#include "stages/export/gltf_writer.h"
#include "stages/export/marching_cubes.h"
#include "stages/export/occupancy_grid.h"
#include "stages/export/octomap_writer.h"
#include "stages/export/tsdf.h"

namespace recon {

// Options of the export stage itself (YAML section "export").
struct ExportOptions {
  bool mesh = true;            // write mesh.glb and mesh.ply (TSDF + marching cubes)
  bool octomap = true;         // write map.bt, map.ot and the 2D occupancy grid
  bool cloud = true;           // write cloud.ply
  int frame_stride = 1;        // fuse every n-th frame of the trajectory
  double cloud_voxel = 0.01;   // m, voxel of cloud.ply's downsampling
  int cloud_pixel_stride = 2;  // px, back-project every n-th pixel into cloud.ply

  void Describe(OptionVisitor& v);
  void Check() const;
};

// The options of every artefact, as configured.
struct ExportConfig {
  ExportOptions export_options;
  TsdfOptions tsdf;
  MeshOptions mesh;
  GltfOptions gltf;
  OctoMapOptions octomap;
  OccupancyGridOptions occupancy;
};

struct ExportInputs {
  const DecodeStage& decode;
  const DepthFilterStage& depth;
  std::map<size_t, StampedPose> trajectory;  // world_from_cam of the frames to fuse (session frame index -> pose)
};

class ExportStage {
 public:
  static constexpr const char* kName = "export";
  // 2: the TSDF volume stored zstd-compressed (tsdf.bin.zst).
  static constexpr int kVersion = 2;

  ExportStage(RunContext* ctx, const ExportInputs& in, const ExportConfig& config);

  // Computes or loads each enabled artefact and writes its files into `out_dir`.
  void Run(const std::filesystem::path& out_dir);

  // Files written (name -> file name in out_dir) and per-artefact figures, for run.json.
  const nlohmann::json& outputs() const { return outputs_; }

 private:
  struct Frame {
    size_t index;
    Eigen::Isometry3d world_from_cam;
  };
  std::string FramesText() const;  // the fused frames' keys and poses, for cache keys
  // cloud.ply's points, averaged per voxel, in first-seen order (deterministic).
  struct CloudCells {
    CellTable index;                        // packed voxel -> position in the sums
    std::vector<Eigen::Vector3d> xyz_sum;   // per voxel, first-seen order
    std::vector<Eigen::Vector4d> rgbn_sum;  // sum of r, g, b and the point count
    std::vector<std::pair<uint64_t, Eigen::Vector3d>> samples;  // one frame's keyed points (reused)
    std::vector<cv::Vec3b> sample_colours;
  };
  static void AddFramePoints(const cv::Mat& depth, const cv::Mat& bgr, const Intrinsics& K, const Eigen::Isometry3d& T,
                             int stride, double voxel, double max_depth, CloudCells* cloud);
  // Feeds every frame, loaded once, to each non-null builder.
  void FuseFrames(const Intrinsics& K, TsdfVolume* volume, OctoMapBuilder* octomap, CloudCells* cloud) const;

  RunContext* ctx_;
  const DecodeStage* decode_;
  const DepthFilterStage* depth_;
  ExportConfig config_;
  std::vector<Frame> frames_;
  nlohmann::json outputs_ = nlohmann::json::object();
};

}  // namespace recon
