// Sparse, block-hashed truncated signed distance volume (Curless & Levoy 1996; KinectFusion,
// Newcombe et al. 2011; voxel hashing, Niessner et al. 2013): the export stage's fusion of all depth
// frames into one implicit surface, meshed by marching_cubes.h.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

#include "pipeline/config/options.h"
#include "pipeline/core/camera.h"

namespace recon {

// Options of the TSDF fusion (YAML section `tsdf`).
struct TsdfOptions {
  double voxel_size = 0.01;         // voxel side, m (1 cm indoors)
  double truncation = 4;            // truncation distance, voxels
  double max_depth = 3.0;           // m; depth beyond is not integrated
  double min_depth = 0.1;           // m; depth nearer is not integrated
  int block_size = 8;               // voxels per block side (blocks are the unit of allocation)
  bool colour = true;               // accumulate colour
  std::string weighting = "depth";  // "depth": w = (sigma(1 m) / sigma(z))^2 with the axial noise model
                                    // sigma = 0.0012 + 0.0019 (z - 0.4)^2 (Nguyen et al. 2012), so w(1 m) = 1;
                                    // "constant": w = 1
  double max_weight = 100;          // accumulated weights saturate here (keeps the map adaptive)
  int pixel_stride = 1;             // allocate blocks from every n-th depth pixel in u and v (speed)

  void Describe(OptionVisitor& v);
  // Range and cross-field checks; throws OptionError(field, message).
  void Check() const;

  double TruncationM() const { return truncation * voxel_size; }  // truncation distance, m
  double BlockSideM() const { return block_size * voxel_size; }   // block side, m
};

// One voxel: normalised truncated distance in [-1, 1], accumulated weight (0: unobserved) and colour.
// Colour is 8.8 fixed point: whole 8-bit levels would freeze the running average once the weight is
// large (an update smaller than half a level rounds away).
struct TsdfVoxel {
  static constexpr float kColourScale = 256.0f;  // fixed-point units per 8-bit level

  float tsdf = 1.0f;
  float weight = 0.0f;
  uint16_t rgb[3] = {0, 0, 0};
  uint16_t pad = 0;  // explicit, so that a voxel has no indeterminate bytes

  Eigen::Vector3f Rgb() const { return Eigen::Vector3f(rgb[0], rgb[1], rgb[2]) / kColourScale; }  // 0..255
};

// The volume: blocks of block_size^3 voxels, allocated where depth was seen, found by their integer
// block coordinates. Voxel (i, j, k) of the world grid has its centre at ((i, j, k) + 0.5) * voxel_size.
class TsdfVolume {
 public:
  explicit TsdfVolume(const TsdfOptions& options);
  TsdfVolume(TsdfVolume&&) = default;
  TsdfVolume& operator=(TsdfVolume&&) = default;

  // Integrates one frame: depth CV_32FC1 in metres (0 / NaN invalid), colour CV_8UC3 BGR of the same
  // size or empty, seen from world_from_cam with the undistorted pinhole K. Allocates the blocks the
  // truncation band around each valid depth pixel touches, then updates every voxel of those blocks
  // with the projective distance along the pixel ray (KinectFusion eq. 6-7) as a weighted running
  // average (Curless & Levoy eq. 5-6). Parallel over blocks; the result does not depend on the
  // thread count. Throws std::invalid_argument on a wrong image type or size.
  void Integrate(const cv::Mat& depth_m, const cv::Mat& bgr, const Intrinsics& K,
                 const Eigen::Isometry3d& world_from_cam);

  size_t blocks() const { return keys_.size(); }  // allocated blocks
  size_t voxels_observed() const;                 // voxels with weight > 0

  // Versioned binary blob: "RTSD", version, the options, the blocks sorted by key, an XXH3-128
  // checksum of everything before it. Equal volumes give equal bytes.
  std::string Serialize() const;
  // Inverse of Serialize; false with a reason (bad magic, version, truncation, checksum) otherwise.
  static bool Deserialize(std::string_view blob, TsdfVolume* out, std::string* error);

  // Signed distance (m, positive in front of the surface) and weight at a world point, trilinear
  // over the 8 surrounding voxel centres; false when any of them is unobserved.
  bool Sample(const Eigen::Vector3d& p, double* sdf_m, double* weight) const;

  const TsdfOptions& options() const { return options_; }
  // Block coordinates of all allocated blocks, sorted (x, then y, then z).
  std::vector<Eigen::Vector3i> SortedBlockKeys() const;
  // The block_size^3 voxels of a block (x fastest, then y, then z), or nullptr when not allocated.
  const TsdfVoxel* FindBlock(const Eigen::Vector3i& key) const;
  // The voxel at world grid index (i, j, k), or nullptr when its block is not allocated.
  const TsdfVoxel* FindVoxel(const Eigen::Vector3i& index) const;

 private:
  using Key = uint64_t;  // packed block coordinates; the order of keys is the (x, y, z) order

  static bool Pack(const Eigen::Vector3i& block, Key* key);
  static Eigen::Vector3i Unpack(Key key);
  // Sorted, unique keys of the blocks the truncation band of the frame touches (Amanatides & Woo 1987
  // traversal of each band segment).
  struct PixelRay {
    Eigen::Vector3d unit;  // unit direction of the sampled pixel's ray, camera frame
    double length;         // length of the ray per unit depth
  };
  std::vector<Key> TouchedBlocks(const cv::Mat& depth_m, const std::vector<PixelRay>& rays,
                                 const Eigen::Isometry3d& world_from_cam) const;
  // The rays of the pixels TouchedBlocks samples (every pixel_stride-th in u and v, row by row),
  // computed once for the intrinsics and image size.
  const std::vector<PixelRay>& PixelRays(const Intrinsics& K, int cols, int rows);
  TsdfVoxel* Allocate(Key key);
  TsdfVoxel* Find(Key key) const;

  TsdfOptions options_;
  int voxels_per_block_ = 0;
  std::unordered_map<Key, uint32_t> index_;       // key -> position in keys_ / voxels_
  std::vector<Key> keys_;                         // in allocation order
  std::vector<std::unique_ptr<TsdfVoxel[]>> voxels_;  // one array of voxels_per_block_ per block
  std::vector<PixelRay> rays_;        // PixelRays' table
  std::array<double, 6> rays_of_{};   // ... for fx, fy, cx, cy, cols, rows
};

}  // namespace recon
