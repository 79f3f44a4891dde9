// A frame's ORB features as the features stage caches them (orb.bin), and the blob's codec. The bytes
// are a contract between the stage and every reader of the cache (the stage on a hit, `recon compare`),
// so the type and its format live in the lower layer, below both. The extraction is in
// stages/features/orb_features.h.
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace recon {

// One keypoint, in pixels of the (undistorted) colour image.
struct Keypoint {
  float x = 0, y = 0;      // px
  float size = 0;          // diameter of the meaningful neighbourhood, px
  float angle = 0;         // orientation, degrees
  float response = 0;      // detector response
  int32_t octave = 0;      // pyramid level it was found on
};

// The features of one frame. Index k refers to the same feature in every vector / descriptor row.
struct FrameFeatures {
  int width = 0, height = 0;                 // image size, px
  std::vector<Keypoint> keypoints;
  cv::Mat descriptors;                       // N x 32, CV_8UC1 (256-bit rBRIEF)
  std::vector<Eigen::Vector3f> points;       // camera-frame 3D point (m); zero where !has_depth[k]
  std::vector<uint8_t> has_depth;            // 1 when the keypoint's depth was valid

  size_t size() const { return keypoints.size(); }
  size_t WithDepth() const;
};

// Versioned binary blob ("RORB" magic, version) of a FrameFeatures, for the cache.
std::string EncodeFeatures(const FrameFeatures& f);
// Inverse of EncodeFeatures; false (with a reason) for bytes that are not such a blob.
bool DecodeFeatures(std::string_view bytes, FrameFeatures* f, std::string* error);

}  // namespace recon
