// The cache blob of a keyframe cloud (EncodeCloud / DecodeCloud).
#include "pipeline/core/cloud_blob.h"

#include <cstdint>
#include <cstring>
#include <stdexcept>
#include <string>

#include "pipeline/core/hash.h"

namespace recon {

// Layout (little-endian): "RCLD" | u32 version | u64 count | f64 voxel_size | f64 fpfh_radius |
// u32 has_fpfh | points (3 f32 each) | normals (3 f32) | intensity (f32) | colour_gradient (3 f32) |
// fpfh (33 f32, if has_fpfh) | XXH3-128 of all the preceding bytes (u64 high, u64 low).

namespace {

constexpr char kMagic[4] = {'R', 'C', 'L', 'D'};
constexpr uint32_t kVersion = 2;
constexpr size_t kHeaderSize = 4 + 4 + 8 + 8 + 8 + 4;
constexpr size_t kFloatsPerPoint = 3 + 3 + 1 + 3;  // and kFpfhSize more with FPFH
constexpr size_t kDigestSize = 16;

template <class T>
void Put(std::string* out, const T& value) {
  out->append(reinterpret_cast<const char*>(&value), sizeof(T));
}

template <class T>
T Get(const char* at) {
  T value;
  std::memcpy(&value, at, sizeof(T));
  return value;
}

}  // namespace

std::string EncodeCloud(const CloudFeatures& cloud) {
  const size_t n = cloud.size();
  const bool has_fpfh = n > 0 && cloud.fpfh.size() == n;
  if (cloud.normals.size() != n || cloud.intensity.size() != n || cloud.colour_gradient.size() != n ||
      (!has_fpfh && !cloud.fpfh.empty()))
    throw std::invalid_argument("EncodeCloud: the cloud's arrays differ in length");
  std::string out;
  out.reserve(kHeaderSize + n * (kFloatsPerPoint + (has_fpfh ? kFpfhSize : 0)) * sizeof(float) + kDigestSize);
  out.append(kMagic, 4);
  Put(&out, kVersion);
  Put(&out, static_cast<uint64_t>(n));
  Put(&out, cloud.voxel_size);
  Put(&out, cloud.fpfh_radius);
  Put(&out, static_cast<uint32_t>(has_fpfh ? 1 : 0));
  for (const auto& p : cloud.points) out.append(reinterpret_cast<const char*>(p.data()), 3 * sizeof(float));
  for (const auto& p : cloud.normals) out.append(reinterpret_cast<const char*>(p.data()), 3 * sizeof(float));
  for (float i : cloud.intensity) Put(&out, i);
  for (const auto& p : cloud.colour_gradient) out.append(reinterpret_cast<const char*>(p.data()), 3 * sizeof(float));
  for (const auto& h : cloud.fpfh) out.append(reinterpret_cast<const char*>(h.data()), kFpfhSize * sizeof(float));
  AppendDigest(&out);
  return out;
}

bool DecodeCloud(std::string_view bytes, CloudFeatures* cloud, std::string* error) {
  const auto fail = [&](const std::string& why) {
    if (error) *error = "cloud blob: " + why;
    return false;
  };
  if (bytes.size() < kHeaderSize + kDigestSize) return fail("truncated (shorter than its header)");
  if (std::memcmp(bytes.data(), kMagic, 4) != 0) return fail("bad magic (not an RCLD blob)");
  const auto version = Get<uint32_t>(bytes.data() + 4);
  if (version != kVersion) return fail("unsupported version " + std::to_string(version));
  const auto count = Get<uint64_t>(bytes.data() + 8);
  const auto has_fpfh = Get<uint32_t>(bytes.data() + 32);
  if (has_fpfh > 1) return fail("bad FPFH flag " + std::to_string(has_fpfh));
  const size_t per_point = (kFloatsPerPoint + (has_fpfh ? kFpfhSize : 0)) * sizeof(float);
  // Compare through division so that a garbled count cannot overflow the size computation.
  const size_t body = bytes.size() - kHeaderSize - kDigestSize;
  if (count > body / per_point || count * per_point != body)
    return fail("size " + std::to_string(bytes.size()) + " does not match its point count " + std::to_string(count));
  if (!HasValidDigest(bytes)) return fail("checksum mismatch (corrupted)");

  CloudFeatures c;
  c.voxel_size = Get<double>(bytes.data() + 16);
  c.fpfh_radius = Get<double>(bytes.data() + 24);
  const size_t n = static_cast<size_t>(count);
  const char* at = bytes.data() + kHeaderSize;
  const auto read_vec3 = [&](std::vector<Eigen::Vector3f>* v) {
    v->resize(n);
    for (auto& p : *v) {
      std::memcpy(p.data(), at, 3 * sizeof(float));
      at += 3 * sizeof(float);
    }
  };
  read_vec3(&c.points);
  read_vec3(&c.normals);
  c.intensity.resize(n);
  if (n > 0) std::memcpy(c.intensity.data(), at, n * sizeof(float));
  at += n * sizeof(float);
  read_vec3(&c.colour_gradient);
  c.fpfh.resize(has_fpfh ? n : 0);
  for (auto& h : c.fpfh) {
    std::memcpy(h.data(), at, kFpfhSize * sizeof(float));
    at += kFpfhSize * sizeof(float);
  }
  *cloud = std::move(c);
  return true;
}

}  // namespace recon
