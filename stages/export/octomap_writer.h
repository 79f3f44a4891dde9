// OctoMap export: a probabilistic occupancy octree (Hornung et al., "OctoMap: an efficient
// probabilistic 3D mapping framework based on octrees", Autonomous Robots 2013) built by casting the
// rays of depth frames from their camera centres, written as
//   .bt  the OcTree's maximum-likelihood map (every known voxel occupied or free, pruned) in OctoMap's
//        compact binary format: what octovis, octomap_server and the octomap tools read;
//   .ot  a ColorOcTree with the full log-odds and the average colour of every voxel (OctoMap's
//        generic format, read with octomap::AbstractOcTree::read).
// Both come from one ColorOcTree. A frame's rays are cast with OctoMap's computeUpdate (what
// insertPointCloud does: each voxel changes at most once per frame, and a voxel holding an endpoint
// is not cleared by the same frame). Voxel colours are the mean of the colours of all endpoints that
// fell into them. Single-threaded and order-stable: the same frames
// in the same order give byte-identical files. OctoMap itself stays behind this header.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include <cstddef>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "pipeline/config/options.h"
#include "pipeline/core/camera.h"

namespace recon {

// Options of the OctoMap builder (OctoMap's defaults where the brief gives none).
struct OctoMapOptions {
  double resolution = 0.05;   // voxel edge at the finest level, m
  double max_range = 4.0;     // m; a longer measurement only clears free space up to this range (no endpoint)
  int pixel_stride = 8;       // cast the rays of every n-th pixel in u and in v (8: 80 x 60 rays at 640 x 480;
                              // 8 px are 1.5 cm at 1 m, 4.5 cm at 3 m: still below the 5 cm voxel)
  double prob_hit = 0.7;      // P(occupied) of a voxel holding a ray's endpoint
  double prob_miss = 0.4;     // P(occupied) of a voxel a ray passes through
  double clamp_min = 0.1192;  // occupancy probabilities are clamped to [clamp_min, clamp_max]: a voxel
  double clamp_max = 0.971;   // stays able to change its state after many equal updates
  double occupancy_threshold = 0.5;  // P(occupied) above which a voxel counts as occupied
  bool discretize = false;    // cast one ray per endpoint voxel (to its centre) instead of one per pixel:
                              // faster at fine strides, slightly different free space
  bool colour = true;         // average endpoint colours into the voxels; false: the .ot has no colours

  void Describe(OptionVisitor& v);
  // Throws OptionError(field, message): ranges, prob_miss < 0.5 < prob_hit, clamp_min < threshold < clamp_max.
  void Check() const;
};

// A leaf of the octree: a known voxel, at the finest level or pruned (8^k equal voxels merged).
struct OctoLeaf {
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();  // world, m
  double size = 0;                                   // edge, m: resolution * 2^k
  bool occupied = false;                             // P(occupied) > occupancy_threshold
};

// What the builder holds.
struct OctoMapStats {
  int frames = 0;             // frames inserted
  size_t rays = 0;            // rays cast (valid depth pixels at the stride)
  size_t nodes = 0;           // nodes of the tree (inner and leaves), what the .ot holds
  size_t leaves = 0;          // its leaves (known voxels, pruned ones counted once)
  size_t occupied_leaves = 0;  // of them occupied
};

// Builds the map frame by frame. A class because the map is the state.
class OctoMapBuilder {
 public:
  // Throws OptionError for invalid options.
  explicit OctoMapBuilder(const OctoMapOptions& options);
  ~OctoMapBuilder();
  OctoMapBuilder(OctoMapBuilder&&) noexcept;
  OctoMapBuilder& operator=(OctoMapBuilder&&) noexcept;

  // Inserts one frame: `depth` CV_32FC1 in metres along the optical axis (0, negative or NaN =
  // invalid), `bgr` CV_8UC3 of the same size (or empty: the frame adds no colour), seen by `camera`
  // (its size must match; distortion is removed from the sampled pixel positions) at world_from_cam.
  // Rays start at the camera centre. Throws std::invalid_argument for wrong image types or sizes.
  void Insert(const cv::Mat& depth, const cv::Mat& bgr, const Intrinsics& camera,
              const Eigen::Isometry3d& world_from_cam);

  // The .bt bytes: the maximum-likelihood tree (every known leaf occupied or free), pruned, in
  // OctoMap's binary format. `nodes` (optional) receives the node count of the tree written, which
  // is what reading the file gives back.
  std::string EncodeBt(size_t* nodes = nullptr) const;
  // The .ot bytes (ColorOcTree::write: log-odds and colour per node, inner nodes averaging their
  // children). It refreshes the colours the tree holds (derived data: the output depends only on the
  // frames inserted), so it must not run concurrently with other calls on the same builder. `nodes`
  // as for EncodeBt. Without options.colour every voxel has OctoMap's "no colour" (white).
  std::string EncodeOt(size_t* nodes = nullptr) const;

  // Centres of the occupied voxels at the finest resolution (pruned leaves expanded), in the tree's
  // traversal order (deterministic).
  std::vector<Eigen::Vector3d> OccupiedVoxelCentres() const;
  // Calls `visit` for every leaf (known voxel) of the map, in traversal order.
  void ForEachLeaf(const std::function<void(const OctoLeaf&)>& visit) const;

  OctoMapStats Stats() const;
  const OctoMapOptions& options() const { return options_; }

 private:
  struct Trees;
  OctoMapOptions options_;
  std::unique_ptr<Trees> trees_;
};

}  // namespace recon
