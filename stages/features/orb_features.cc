// ORB extraction in three steps: oFAST candidates on the pyramid (OpenCV's ORB, Harris-ranked, 3x the
// wanted count), grid bucketing so that texture-rich regions cannot take every slot (the spread that
// ORB-SLAM gets from its per-cell detection, Mur-Artal et al. 2015 sec. III-A), then rBRIEF descriptors
// for the kept keypoints only. Also the versioned cache blob of the result.
#include "stages/features/orb_features.h"

#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <numeric>
#include <stdexcept>

#include "pipeline/core/hash.h"

namespace recon {

void OrbOptions::Describe(OptionVisitor& v) {
  v.Field("max_features", &max_features, Range(1, 100000).Doc("keypoints per frame"));
  v.Field("levels", &levels, Range(1, 16).Doc("pyramid levels"));
  v.Field("scale_factor", &scale_factor, Range(1, 2).Doc("scale between pyramid levels, > 1"));
  v.Field("fast_threshold", &fast_threshold, Range(1, 254).Doc("FAST threshold, intensity units (0..255)"));
  v.Field("edge_threshold", &edge_threshold, Range(15, 128).Doc("border without keypoints, px (>= patch radius 15)"));
  v.Field("grid_cols", &grid_cols, Range(1, 64).Doc("bucketing grid columns (cells)"));
  v.Field("grid_rows", &grid_rows, Range(1, 64).Doc("bucketing grid rows (cells)"));
  v.Field("min_depth", &min_depth, Range(0, 1000).Doc("m, nearer keypoint depth counts as missing"));
  v.Field("max_depth", &max_depth, Range(0, 1000).Doc("m, farther keypoint depth counts as missing"));
}

void OrbOptions::Check() const {
  CheckSpecs(*this);
  if (!(scale_factor > 1 && scale_factor <= 2)) throw OptionError("scale_factor", "must be in (1, 2]");
  if (!(min_depth >= 0)) throw OptionError("min_depth", "must be >= 0 (m)");
  if (!(max_depth > min_depth)) throw OptionError("max_depth", "must be greater than min_depth (m)");
}

size_t FrameFeatures::WithDepth() const {
  return static_cast<size_t>(std::count(has_depth.begin(), has_depth.end(), uint8_t{1}));
}

namespace {

constexpr int kPatchSize = 31;         // rBRIEF patch side, px (Rublee et al. 2011)
constexpr int kCandidateFactor = 3;    // candidates detected per wanted keypoint, before bucketing
constexpr int kDescriptorBytes = 32;   // 256-bit rBRIEF
constexpr uint32_t kBlobVersion = 1;
constexpr char kBlobMagic[4] = {'R', 'O', 'R', 'B'};

cv::Mat ToGrey(const cv::Mat& image) {
  if (image.depth() != CV_8U) throw std::invalid_argument("ExtractOrb: colour image must be 8-bit");
  cv::Mat grey;
  switch (image.channels()) {
    case 1: return image;
    case 3: cv::cvtColor(image, grey, cv::COLOR_BGR2GRAY); return grey;
    case 4: cv::cvtColor(image, grey, cv::COLOR_BGRA2GRAY); return grey;
    default: throw std::invalid_argument("ExtractOrb: colour image must have 1, 3 or 4 channels");
  }
}

// Candidate indices ordered strongest first; equal responses keep the detector's order.
std::vector<int> ByResponse(const std::vector<cv::KeyPoint>& kps, std::vector<int> idx) {
  std::stable_sort(idx.begin(), idx.end(), [&](int l, int r) { return kps[l].response > kps[r].response; });
  return idx;
}

// Chooses up to `budget` candidates spread over a cols x rows grid by water-filling: every cell
// gets the same share L, or all it has when it has fewer; the share is the largest L that fits the
// budget, and the slots left over (fewer than the cells still holding candidates) go to those cells'
// next candidates by response. A cell thus never exceeds its fair share by more than one.
std::vector<int> BucketKeypoints(const std::vector<cv::KeyPoint>& kps, int width, int height, int cols, int rows,
                                 int budget) {
  const int cells = cols * rows;
  std::vector<std::vector<int>> in_cell(cells);
  const double cell_w = static_cast<double>(width) / cols, cell_h = static_cast<double>(height) / rows;
  std::vector<int> all(kps.size());
  std::iota(all.begin(), all.end(), 0);
  for (int k : ByResponse(kps, all)) {
    const int c = std::clamp(static_cast<int>(kps[k].pt.x / cell_w), 0, cols - 1);
    const int r = std::clamp(static_cast<int>(kps[k].pt.y / cell_h), 0, rows - 1);
    in_cell[r * cols + c].push_back(k);  // each cell stays ordered strongest first
  }
  budget = std::min<int>(budget, static_cast<int>(kps.size()));
  auto used = [&](int share) {
    long total = 0;
    for (const auto& cell : in_cell) total += std::min<long>(static_cast<long>(cell.size()), share);
    return total;
  };
  int share = 0;  // largest share with used(share) <= budget, by bisection (used is monotone)
  for (int hi = budget + 1; share + 1 < hi;) {
    const int mid = share + (hi - share) / 2;
    (used(mid) <= budget ? share : hi) = mid;
  }
  std::vector<int> kept, next;
  for (const auto& cell : in_cell) {
    const size_t take = std::min(cell.size(), static_cast<size_t>(share));
    kept.insert(kept.end(), cell.begin(), cell.begin() + static_cast<long>(take));
    if (cell.size() > take) next.push_back(cell[take]);
  }
  next = ByResponse(kps, next);
  const size_t extra = std::min(next.size(), static_cast<size_t>(budget) - kept.size());
  kept.insert(kept.end(), next.begin(), next.begin() + static_cast<long>(extra));
  return kept;
}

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

FrameFeatures ExtractOrb(const cv::Mat& bgr, const cv::Mat& depth_m, const Intrinsics& K, const OrbOptions& options) {
  options.Check();
  FrameFeatures out;
  out.descriptors = cv::Mat(0, kDescriptorBytes, CV_8UC1);
  if (bgr.empty()) return out;
  if (!depth_m.empty() && (depth_m.type() != CV_32FC1 || depth_m.size() != bgr.size()))
    throw std::invalid_argument("ExtractOrb: depth must be CV_32FC1 of the colour image's size");
  out.width = bgr.cols;
  out.height = bgr.rows;
  const cv::Mat grey = ToGrey(bgr);

  // Only levels that can hold a keypoint inside their border: OpenCV's pyramid fails on levels that
  // round to nothing (tiny images), and such levels would yield no keypoints anyway.
  const double min_side = 2.0 * options.edge_threshold + 1;
  int levels = 0;
  while (levels < options.levels && std::min(grey.cols, grey.rows) / std::pow(options.scale_factor, levels) >= min_side)
    ++levels;
  if (levels == 0) return out;
  cv::Ptr<cv::ORB> orb = cv::ORB::create(options.max_features * kCandidateFactor,
                                         static_cast<float>(options.scale_factor), levels,
                                         options.edge_threshold, 0, 2, cv::ORB::HARRIS_SCORE, kPatchSize,
                                         options.fast_threshold);
  std::vector<cv::KeyPoint> candidates;
  orb->detect(grey, candidates);
  const std::vector<int> chosen =
      BucketKeypoints(candidates, grey.cols, grey.rows, options.grid_cols, options.grid_rows, options.max_features);
  std::vector<cv::KeyPoint> kept;
  kept.reserve(chosen.size());
  for (int k : chosen) kept.push_back(candidates[k]);
  // Grouped by level (strongest first within one) as OpenCV's compute() would regroup them anyway.
  std::stable_sort(kept.begin(), kept.end(), [](const cv::KeyPoint& l, const cv::KeyPoint& r) {
    return l.octave != r.octave ? l.octave < r.octave : l.response > r.response;
  });
  cv::Mat descriptors;
  if (!kept.empty()) orb->compute(grey, kept, descriptors);
  if (kept.empty() || descriptors.empty()) return out;

  const size_t n = kept.size();
  out.descriptors = descriptors;
  out.keypoints.resize(n);
  out.points.assign(n, Eigen::Vector3f::Zero());
  out.has_depth.assign(n, 0);
  for (size_t k = 0; k < n; ++k) {
    const cv::KeyPoint& kp = kept[k];
    out.keypoints[k] = {kp.pt.x, kp.pt.y, kp.size, kp.angle, kp.response, kp.octave};
    if (depth_m.empty()) continue;
    const int col = std::clamp(static_cast<int>(std::lround(kp.pt.x)), 0, depth_m.cols - 1);
    const int row = std::clamp(static_cast<int>(std::lround(kp.pt.y)), 0, depth_m.rows - 1);
    const float z = depth_m.at<float>(row, col);
    // Written so that NaN fails every comparison and counts as missing.
    if (!(z > 0 && z >= options.min_depth && z <= options.max_depth)) continue;
    out.points[k] = K.Backproject(kp.pt.x, kp.pt.y, z).cast<float>();
    out.has_depth[k] = 1;
  }
  return out;
}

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
