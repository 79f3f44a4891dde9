// The cache blob of a frame's ORB features (EncodeFeatures / DecodeFeatures).
#include "pipeline/core/features_blob.h"

#include <algorithm>
#include <cstring>
#include <stdexcept>

#include "pipeline/core/hamming.h"
#include "pipeline/core/hash.h"

namespace recon {

// Layout (little-endian): "RORB" | u32 version | u32 width | u32 height | u32 count | u32 descriptor
// bytes (32) | per keypoint: x, y, size, angle, response (f32), octave (i32) | descriptors (count x 32
// bytes) | points (3 f32 each) | has_depth (u8 each) | XXH3-128 of all the preceding bytes (u64 low,
// u64 high).

size_t FrameFeatures::WithDepth() const {
  return static_cast<size_t>(std::count(has_depth.begin(), has_depth.end(), uint8_t{1}));
}

namespace {

constexpr uint32_t kBlobVersion = 1;
constexpr char kBlobMagic[4] = {'R', 'O', 'R', 'B'};

// Little-endian fixed-width fields, whatever the host.
void PutU32(std::string* out, uint32_t v) {
  for (int s = 0; s < 32; s += 8) out->push_back(static_cast<char>((v >> s) & 0xff));
}
void PutF32(std::string* out, float f) {
  uint32_t v;
  std::memcpy(&v, &f, 4);
  PutU32(out, v);
}
void PutU64(std::string* out, uint64_t v) {
  PutU32(out, static_cast<uint32_t>(v));
  PutU32(out, static_cast<uint32_t>(v >> 32));
}

// Reads the fields PutU32/PutF32 wrote; the caller has checked the total length beforehand.
class BlobReader {
 public:
  explicit BlobReader(std::string_view bytes) : bytes_(bytes) {}
  uint32_t U32() {
    uint32_t v = 0;
    for (int s = 0; s < 32; s += 8) v |= static_cast<uint32_t>(static_cast<uint8_t>(bytes_[pos_++])) << s;
    return v;
  }
  int32_t I32() { return static_cast<int32_t>(U32()); }
  float F32() {
    const uint32_t v = U32();
    float f;
    std::memcpy(&f, &v, 4);
    return f;
  }
  uint64_t U64() {
    const uint64_t lo = U32();
    return lo | (static_cast<uint64_t>(U32()) << 32);
  }
  const char* Take(size_t n) {
    const char* p = bytes_.data() + pos_;
    pos_ += n;
    return p;
  }
  size_t pos() const { return pos_; }

 private:
  std::string_view bytes_;
  size_t pos_ = 0;
};

constexpr size_t kHeaderBytes = 4 + 5 * 4;                      // magic, version, width, height, count, row bytes
constexpr size_t kPerFeatureBytes = 6 * 4 + kDescriptorBytes + 3 * 4 + 1;
constexpr size_t kDigestBytes = 16;

bool Fail(std::string* error, const std::string& why) {
  if (error) *error = "features blob: " + why;
  return false;
}

}  // namespace

std::string EncodeFeatures(const FrameFeatures& f) {
  const size_t n = f.keypoints.size();
  if (f.points.size() != n || f.has_depth.size() != n || static_cast<size_t>(f.descriptors.rows) != n ||
      (n > 0 && (f.descriptors.cols != kDescriptorBytes || f.descriptors.type() != CV_8UC1)))
    throw std::invalid_argument("EncodeFeatures: inconsistent FrameFeatures");
  std::string out;
  out.reserve(kHeaderBytes + n * kPerFeatureBytes + kDigestBytes);
  out.append(kBlobMagic, 4);
  PutU32(&out, kBlobVersion);
  PutU32(&out, static_cast<uint32_t>(f.width));
  PutU32(&out, static_cast<uint32_t>(f.height));
  PutU32(&out, static_cast<uint32_t>(n));
  PutU32(&out, kDescriptorBytes);
  for (const Keypoint& k : f.keypoints) {
    for (float v : {k.x, k.y, k.size, k.angle, k.response}) PutF32(&out, v);
    PutU32(&out, static_cast<uint32_t>(k.octave));
  }
  for (size_t k = 0; k < n; ++k) out.append(f.descriptors.ptr<char>(static_cast<int>(k)), kDescriptorBytes);
  for (const Eigen::Vector3f& p : f.points)
    for (int c = 0; c < 3; ++c) PutF32(&out, p[c]);
  out.append(reinterpret_cast<const char*>(f.has_depth.data()), n);
  const Digest digest = HashBytes(out.data(), out.size());  // guards against bytes changed in place
  PutU64(&out, digest.low);
  PutU64(&out, digest.high);
  return out;
}

bool DecodeFeatures(std::string_view bytes, FrameFeatures* f, std::string* error) {
  if (bytes.size() < kHeaderBytes + kDigestBytes) return Fail(error, "truncated header");
  if (std::memcmp(bytes.data(), kBlobMagic, 4) != 0) return Fail(error, "bad magic (not an RORB blob)");
  BlobReader in(bytes);
  in.Take(4);
  const uint32_t version = in.U32();
  if (version != kBlobVersion) return Fail(error, "unsupported version " + std::to_string(version));
  const int32_t width = in.I32(), height = in.I32();
  const uint32_t n = in.U32(), row_bytes = in.U32();
  if (width < 0 || height < 0 || width > (1 << 16) || height > (1 << 16)) return Fail(error, "bad image size");
  if (row_bytes != kDescriptorBytes) return Fail(error, "descriptor size is not 32 bytes");
  const uint64_t expected = kHeaderBytes + static_cast<uint64_t>(n) * kPerFeatureBytes + kDigestBytes;
  if (bytes.size() < expected) return Fail(error, "truncated: " + std::to_string(n) + " features need " +
                                                      std::to_string(expected) + " bytes, have " +
                                                      std::to_string(bytes.size()));
  if (bytes.size() > expected) return Fail(error, "trailing bytes after the features");
  const Digest actual = HashBytes(bytes.data(), expected - kDigestBytes);
  BlobReader tail(bytes.substr(expected - kDigestBytes));
  const uint64_t low = tail.U64(), high = tail.U64();
  if (actual.low != low || actual.high != high) return Fail(error, "checksum mismatch (corrupted)");

  FrameFeatures out;
  out.width = width;
  out.height = height;
  out.keypoints.resize(n);
  for (Keypoint& k : out.keypoints) {
    k.x = in.F32(), k.y = in.F32(), k.size = in.F32(), k.angle = in.F32(), k.response = in.F32();
    k.octave = in.I32();
  }
  out.descriptors = cv::Mat(static_cast<int>(n), kDescriptorBytes, CV_8UC1);
  if (n > 0) std::memcpy(out.descriptors.data, in.Take(n * kDescriptorBytes), n * kDescriptorBytes);
  out.points.resize(n);
  for (Eigen::Vector3f& p : out.points) p = {in.F32(), in.F32(), in.F32()};
  const char* flags = in.Take(n);
  out.has_depth.assign(flags, flags + n);
  for (uint8_t h : out.has_depth)
    if (h > 1) return Fail(error, "has_depth flag is neither 0 nor 1");
  *f = std::move(out);
  return true;
}

}  // namespace recon
