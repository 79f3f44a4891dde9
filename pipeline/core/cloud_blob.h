// A keyframe's cloud as the features_3d stage caches it (cloud.bin), and the blob's codec. The bytes
// are a contract between the stage and every reader of the cache (the stage on a hit, `recon compare`),
// so the type and its format live in the lower layer, below both. The algorithms that build the cloud
// are in stages/features/cloud_features.h.
#pragma once

#include <Eigen/Core>

#include <array>
#include <cstddef>
#include <string>
#include <string_view>
#include <vector>

namespace recon {

constexpr int kFpfhSize = 33;
using FpfhDescriptor = std::array<float, kFpfhSize>;

// A keyframe's cloud in its camera frame. Index k refers to the same point in every vector.
struct CloudFeatures {
  double voxel_size = 0;                          // m, leaf size it was built with
  std::vector<Eigen::Vector3f> points;            // m, camera frame
  std::vector<Eigen::Vector3f> normals;           // unit, oriented towards the camera
  std::vector<float> intensity;                   // [0, 1], mean of the voxel's pixels (0.299 R + 0.587 G + 0.114 B)
  std::vector<Eigen::Vector3f> colour_gradient;   // d_p of Park et al. eq. 10: intensity gradient on the tangent plane, 1/m
  std::vector<FpfhDescriptor> fpfh;               // one histogram per point, or none (cloud.fpfh: on_demand)
  double fpfh_radius = 0;                         // m, the radius of `fpfh`, or to compute them at

  size_t size() const { return points.size(); }
  bool has_fpfh() const { return fpfh.size() == points.size(); }
};

// Versioned binary blob ("RCLD" magic, version, checksum) for the cache.
std::string EncodeCloud(const CloudFeatures& cloud);
bool DecodeCloud(std::string_view bytes, CloudFeatures* cloud, std::string* error);

}  // namespace recon
