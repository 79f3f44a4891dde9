#include "stages/export/tsdf.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <array>
#include <climits>
#include <cmath>
#include <cstring>
#include <limits>
#include <stdexcept>

#include "pipeline/core/depth_noise.h"
#include "pipeline/core/hash.h"

namespace recon {

void TsdfOptions::Describe(OptionVisitor& v) {
  v.Field("voxel_size", &voxel_size, Range(1e-3, 1).Doc("voxel side, m"));
  v.Field("truncation", &truncation, Range(1, 64).Doc("truncation distance, voxels"));
  v.Field("max_depth", &max_depth, Range(0, 100).Doc("depth beyond is not integrated, m"));
  v.Field("min_depth", &min_depth, Range(0, 100).Doc("depth nearer is not integrated, m"));
  v.Field("block_size", &block_size, Range(2, 32).Doc("voxels per block side (unit of allocation)"));
  v.Field("colour", &colour, Any().Doc("accumulate colour"));
  v.Field("weighting", &weighting,
          OneOf({"depth", "constant"}).Doc("per-measurement weight: depth (1/sigma(z)^2, 1 at 1 m) | constant (1)"));
  v.Field("max_weight", &max_weight, Range(1e-3, 1e9).Doc("accumulated weights saturate here"));
  v.Field("pixel_stride", &pixel_stride, Range(1, 64).Doc("allocate blocks from every n-th depth pixel, px"));
}

void TsdfOptions::Check() const {
  CheckSpecs(*this);
  if (!(max_depth > min_depth)) throw OptionError("max_depth", "must be greater than min_depth (m)");
}

namespace {

constexpr int kKeyBits = 21;  // per block coordinate: +-2^20 blocks (84 km at 1 cm voxels, 8 per block)
constexpr int64_t kKeyOffset = int64_t{1} << (kKeyBits - 1);
constexpr uint64_t kKeyMask = (uint64_t{1} << kKeyBits) - 1;
constexpr char kMagic[4] = {'R', 'T', 'S', 'D'};
constexpr uint32_t kVersion = 1;
constexpr int kAllocRows = 8;  // sampled depth rows per allocation task

// Weight of a measurement at depth z: inverse variance of the axial noise (Nguyen et al. 2012),
// normalised to 1 at 1 m.
double MeasurementWeight(double z, bool depth_weighting) {
  if (!depth_weighting) return 1.0;
  const double ratio = KinectDepthSigma(1.0) / KinectDepthSigma(z);
  return ratio * ratio;
}

int FloorDiv(int a, int b) { return a >= 0 ? a / b : -((-a + b - 1) / b); }

// A small direct-mapped set that drops most repeats of the keys neighbouring pixels produce; what
// slips through is removed by the final sort + unique.
class RecentKeys {
 public:
  RecentKeys() { slots_.fill(std::numeric_limits<uint64_t>::max()); }
  bool Insert(uint64_t key) {
    uint64_t& slot = slots_[(key * 0x9E3779B97F4A7C15ull) >> 56];
    if (slot == key) return false;
    slot = key;
    return true;
  }

 private:
  std::array<uint64_t, 256> slots_;
};

// The cell (unit grid) holding p.
Eigen::Vector3i CellOfPoint(const Eigen::Vector3d& p) {
  return Eigen::Vector3i(static_cast<int>(std::floor(p.x())), static_cast<int>(std::floor(p.y())),
                         static_cast<int>(std::floor(p.z())));
}

// Where, as a fraction of d, the segment a + t d starting in `cell` first crosses a face of it on
// `axis` (infinity when it does not move along the axis).
double FirstCrossing(const Eigen::Vector3d& a, const Eigen::Vector3d& d, const Eigen::Vector3i& cell, int axis) {
  if (d[axis] > 0) return (cell[axis] + 1 - a[axis]) / d[axis];
  if (d[axis] < 0) return (cell[axis] - a[axis]) / d[axis];
  return std::numeric_limits<double>::infinity();
}

// Visits the cells (unit grid) a segment a -> b crosses, in order (Amanatides & Woo 1987).
template <class Visit>
void TraverseSegment(const Eigen::Vector3d& a, const Eigen::Vector3d& b, Visit&& visit) {
  Eigen::Vector3i cell = CellOfPoint(a);
  const Eigen::Vector3i end = CellOfPoint(b);
  const Eigen::Vector3d d = b - a;
  Eigen::Vector3i step;
  Eigen::Vector3d t_max, t_delta;
  for (int i = 0; i < 3; ++i) {
    step[i] = d[i] > 0 ? 1 : d[i] < 0 ? -1 : 0;
    t_max[i] = FirstCrossing(a, d, cell, i);
    t_delta[i] = step[i] != 0 ? step[i] / d[i] : std::numeric_limits<double>::infinity();
  }
  const int steps = (end - cell).cwiseAbs().sum();
  visit(cell);
  for (int k = 0; k < steps; ++k) {
    int axis = 0;
    if (t_max[1] < t_max[axis]) axis = 1;
    if (t_max[2] < t_max[axis]) axis = 2;
    cell[axis] += step[axis];
    t_max[axis] += t_delta[axis];
    visit(cell);
  }
}

// What the voxel update needs of one frame.
struct FrameView {
  const cv::Mat* depth;
  const cv::Mat* bgr;  // nullptr: no colour
  Intrinsics K;
  Eigen::Isometry3d cam_from_world;
  double voxel_size, trunc_m, min_depth, max_depth, max_weight;
  bool depth_weighting;
  int block_size;
};

// Projective TSDF update of one block (KinectFusion eq. 6-7, Curless & Levoy eq. 5-6): each voxel
// depends only on itself and the frame, so blocks may be updated in any order, in parallel.
void UpdateBlock(const FrameView& f, const Eigen::Vector3i& block, TsdfVoxel* voxels) {
  const int bs = f.block_size;
  const Eigen::Vector3d first_w = (block.cast<double>() * bs + Eigen::Vector3d::Constant(0.5)) * f.voxel_size;
  const Eigen::Vector3d first = f.cam_from_world * first_w;
  const Eigen::Matrix3d step = f.cam_from_world.linear() * f.voxel_size;
  const double max_u = f.depth->cols - 0.5, max_v = f.depth->rows - 0.5;
  const double min_z = std::max(1e-6, f.min_depth - f.trunc_m);
  TsdfVoxel* voxel = voxels;
  for (int z = 0; z < bs; ++z) {
    for (int y = 0; y < bs; ++y) {
      const Eigen::Vector3d row = first + step.col(2) * z + step.col(1) * y;
      for (int x = 0; x < bs; ++x, ++voxel) {
        const Eigen::Vector3d p = row + step.col(0) * x;
        if (p.z() < min_z) continue;
        const double xn = p.x() / p.z(), yn = p.y() / p.z();
        const double u = f.K.fx * xn + f.K.cx, v = f.K.fy * yn + f.K.cy;
        if (!(u > -0.5 && u < max_u && v > -0.5 && v < max_v)) continue;
        const int iu = static_cast<int>(u + 0.5), iv = static_cast<int>(v + 0.5);  // nearest pixel
        const double d = f.depth->ptr<float>(iv)[iu];
        if (!(d >= f.min_depth && d <= f.max_depth)) continue;  // also rejects 0 and NaN
        // Distance along the pixel ray (depth difference times the ray length per unit depth).
        const double sdf = (d - p.z()) * std::sqrt(1 + xn * xn + yn * yn);
        if (sdf < -f.trunc_m) continue;  // occluded: nothing known behind the band
        const double tsdf = std::min(1.0, sdf / f.trunc_m);
        const double w = MeasurementWeight(d, f.depth_weighting);
        const double w_old = voxel->weight, w_sum = w_old + w;
        voxel->tsdf = static_cast<float>((voxel->tsdf * w_old + tsdf * w) / w_sum);
        if (f.bgr && sdf < f.trunc_m) {
          const cv::Vec3b& c = f.bgr->ptr<cv::Vec3b>(iv)[iu];
          for (int k = 0; k < 3; ++k) {
            const double obs = c[2 - k] * static_cast<double>(TsdfVoxel::kColourScale);  // BGR -> RGB
            voxel->rgb[k] = static_cast<uint16_t>((voxel->rgb[k] * w_old + obs * w) / w_sum + 0.5);
          }
        }
        voxel->weight = static_cast<float>(std::min(w_sum, f.max_weight));
      }
    }
  }
}

template <class T>
void Put(std::string* out, const T& value) {
  out->append(reinterpret_cast<const char*>(&value), sizeof(T));
}

// Bounds-checked little-endian reader over a blob.
class Reader {
 public:
  explicit Reader(std::string_view data) : data_(data) {}
  template <class T>
  bool Get(T* value) {
    if (data_.size() - pos_ < sizeof(T)) return false;
    std::memcpy(value, data_.data() + pos_, sizeof(T));
    pos_ += sizeof(T);
    return true;
  }
  bool GetString(std::string* s) {
    uint32_t n = 0;
    if (!Get(&n) || data_.size() - pos_ < n) return false;
    s->assign(data_.data() + pos_, n);
    pos_ += n;
    return true;
  }
  size_t remaining() const { return data_.size() - pos_; }

 private:
  std::string_view data_;
  size_t pos_ = 0;
};

constexpr size_t kSerialVoxelBytes = 2 * sizeof(float) + 3 * sizeof(uint16_t);

}  // namespace

TsdfVolume::TsdfVolume(const TsdfOptions& options) : options_(options) {
  options_.Check();
  voxels_per_block_ = options_.block_size * options_.block_size * options_.block_size;
}

bool TsdfVolume::Pack(const Eigen::Vector3i& block, Key* key) {
  Key k = 0;
  for (int i = 0; i < 3; ++i) {
    const int64_t c = int64_t{block[i]} + kKeyOffset;
    if (c < 0 || c > static_cast<int64_t>(kKeyMask)) return false;
    k = (k << kKeyBits) | static_cast<Key>(c);
  }
  *key = k;
  return true;
}

Eigen::Vector3i TsdfVolume::Unpack(Key key) {
  Eigen::Vector3i b;
  for (int i = 2; i >= 0; --i, key >>= kKeyBits) b[i] = static_cast<int>(int64_t(key & kKeyMask) - kKeyOffset);
  return b;
}

TsdfVoxel* TsdfVolume::Find(Key key) const {
  const auto it = index_.find(key);
  return it == index_.end() ? nullptr : voxels_[it->second].get();
}

TsdfVoxel* TsdfVolume::Allocate(Key key) {
  const auto [it, inserted] = index_.emplace(key, static_cast<uint32_t>(keys_.size()));
  if (inserted) {
    keys_.push_back(key);
    voxels_.push_back(std::make_unique<TsdfVoxel[]>(voxels_per_block_));
  }
  return voxels_[it->second].get();
}

const std::vector<TsdfVolume::PixelRay>& TsdfVolume::PixelRays(const Intrinsics& K, int cols, int rows) {
  const int stride = options_.pixel_stride;
  const std::array<double, 6> of{K.fx, K.fy, K.cx, K.cy, static_cast<double>(cols), static_cast<double>(rows)};
  if (of == rays_of_ && !rays_.empty()) return rays_;
  rays_of_ = of;
  rays_.clear();
  for (int v = 0; v < rows; v += stride)
    for (int u = 0; u < cols; u += stride) {
      const Eigen::Vector3d ray((u - K.cx) / K.fx, (v - K.cy) / K.fy, 1.0);
      const double length = ray.norm();
      rays_.push_back({ray / length, length});
    }
  return rays_;
}

std::vector<TsdfVolume::Key> TsdfVolume::TouchedBlocks(const cv::Mat& depth_m, const std::vector<PixelRay>& rays,
                                                       const Eigen::Isometry3d& world_from_cam) const {
  const int stride = options_.pixel_stride;
  const int sampled_rows = (depth_m.rows + stride - 1) / stride;
  const int sampled_cols = (depth_m.cols + stride - 1) / stride;
  const int tasks = (sampled_rows + kAllocRows - 1) / kAllocRows;
  const double trunc = options_.TruncationM(), inv_side = 1.0 / options_.BlockSideM();
  const Eigen::Matrix3d R = world_from_cam.linear();
  const Eigen::Vector3d centre = world_from_cam.translation() * inv_side;  // in block units
  std::vector<std::vector<Key>> per_task(tasks);
  tbb::parallel_for(tbb::blocked_range<int>(0, tasks, 1), [&](const tbb::blocked_range<int>& range) {
    for (int task = range.begin(); task != range.end(); ++task) {
      RecentKeys recent;
      std::vector<Key>& out = per_task[task];
      const auto emit = [&](const Eigen::Vector3i& b) {
        Key key;
        if (Pack(b, &key) && recent.Insert(key)) out.push_back(key);
      };
      const int row_end = std::min(sampled_rows, (task + 1) * kAllocRows);
      for (int row = task * kAllocRows; row < row_end; ++row) {
        const float* depth = depth_m.ptr<float>(row * stride);
        const PixelRay* ray = rays.data() + static_cast<size_t>(row) * sampled_cols;
        // The cells of the previous pixel's band, when it crossed at most two faces.
        Eigen::Vector3i last_a(INT_MIN, 0, 0), last_b(INT_MIN, 0, 0), last_middle(INT_MIN, 0, 0);
        for (int u = 0; u < depth_m.cols; u += stride, ++ray) {
          const double d = depth[u];
          if (!(d >= options_.min_depth && d <= options_.max_depth)) continue;
          const Eigen::Vector3d dir = R * ray->unit * inv_side;
          const double r = d * ray->length;  // distance to the measured point along the ray, m
          const Eigen::Vector3d a = centre + dir * (r - trunc), b = centre + dir * (r + trunc);
          const Eigen::Vector3i cell_a = CellOfPoint(a), cell_b = CellOfPoint(b);
          // A band within one cell, or crossing one face, touches exactly its two end cells. Across
          // two faces the middle cell is the one the face crossed first opens, by the traversal's
          // own FirstCrossing comparison, without the rest of its set-up.
          // Only bands crossing three or more faces (rare: the band is one block side long) are
          // traversed. Neighbouring pixels mostly touch the same cells: those are not emitted again.
          const Eigen::Vector3i delta = cell_b - cell_a;
          const int faces = delta.cwiseAbs().sum();
          if (faces <= 1) {
            if (cell_a == last_a && cell_b == last_b) continue;
            last_a = cell_a, last_b = cell_b;
            emit(cell_a);
            if (faces == 1) emit(cell_b);
            continue;
          }
          if (faces == 2) {
            int i = -1, j = -1;  // the axes crossed, i < j (j < 0: one axis crossed twice)
            for (int axis = 0; axis < 3; ++axis)
              if (delta[axis] != 0) (i < 0 ? i : j) = axis;
            Eigen::Vector3i middle = cell_a;
            if (j < 0) {
              middle[i] += delta[i] / 2;
            } else {
              const Eigen::Vector3d seg = b - a;  // TraverseSegment's own first crossings decide
              const int first = FirstCrossing(a, seg, cell_a, j) < FirstCrossing(a, seg, cell_a, i) ? j : i;
              middle[first] += delta[first];
            }
            if (cell_a == last_a && cell_b == last_b && middle == last_middle) continue;
            last_a = cell_a, last_b = cell_b, last_middle = middle;
            emit(cell_a);
            emit(middle);
            emit(cell_b);
            continue;
          }
          TraverseSegment(a, b, emit);
        }
      }
    }
  });
  std::vector<Key> keys;
  for (const auto& t : per_task) keys.insert(keys.end(), t.begin(), t.end());
  std::sort(keys.begin(), keys.end());
  keys.erase(std::unique(keys.begin(), keys.end()), keys.end());
  return keys;
}

void TsdfVolume::Integrate(const cv::Mat& depth_m, const cv::Mat& bgr, const Intrinsics& K,
                           const Eigen::Isometry3d& world_from_cam) {
  if (depth_m.empty()) return;
  if (depth_m.type() != CV_32FC1) throw std::invalid_argument("TsdfVolume::Integrate: depth must be CV_32FC1 (m)");
  if (!bgr.empty() && (bgr.type() != CV_8UC3 || bgr.size() != depth_m.size()))
    throw std::invalid_argument("TsdfVolume::Integrate: colour must be CV_8UC3 BGR of the depth's size, or empty");
  // Allocation in sorted key order, so that the block layout is the same for any thread count.
  const std::vector<Key> touched = TouchedBlocks(depth_m, PixelRays(K, depth_m.cols, depth_m.rows), world_from_cam);
  std::vector<TsdfVoxel*> arrays(touched.size());
  for (size_t i = 0; i < touched.size(); ++i) arrays[i] = Allocate(touched[i]);

  const FrameView frame{&depth_m,
                        options_.colour && !bgr.empty() ? &bgr : nullptr,
                        K,
                        world_from_cam.inverse(),
                        options_.voxel_size,
                        options_.TruncationM(),
                        options_.min_depth,
                        options_.max_depth,
                        options_.max_weight,
                        options_.weighting == "depth",
                        options_.block_size};
  tbb::parallel_for(tbb::blocked_range<size_t>(0, touched.size(), 4), [&](const tbb::blocked_range<size_t>& r) {
    for (size_t i = r.begin(); i != r.end(); ++i) UpdateBlock(frame, Unpack(touched[i]), arrays[i]);
  });
}

size_t TsdfVolume::voxels_observed() const {
  size_t n = 0;
  for (const auto& block : voxels_)
    for (int i = 0; i < voxels_per_block_; ++i) n += block[i].weight > 0;
  return n;
}

std::vector<Eigen::Vector3i> TsdfVolume::SortedBlockKeys() const {
  std::vector<Key> sorted = keys_;
  std::sort(sorted.begin(), sorted.end());
  std::vector<Eigen::Vector3i> out;
  out.reserve(sorted.size());
  for (Key k : sorted) out.push_back(Unpack(k));
  return out;
}

const TsdfVoxel* TsdfVolume::FindBlock(const Eigen::Vector3i& block) const {
  Key key;
  return Pack(block, &key) ? Find(key) : nullptr;
}

const TsdfVoxel* TsdfVolume::FindVoxel(const Eigen::Vector3i& index) const {
  const int bs = options_.block_size;
  const Eigen::Vector3i block(FloorDiv(index.x(), bs), FloorDiv(index.y(), bs), FloorDiv(index.z(), bs));
  const TsdfVoxel* voxels = FindBlock(block);
  if (!voxels) return nullptr;
  const Eigen::Vector3i local = index - block * bs;
  return voxels + local.x() + bs * (local.y() + bs * local.z());
}

bool TsdfVolume::Sample(const Eigen::Vector3d& p, double* sdf_m, double* weight) const {
  const Eigen::Vector3d g = p / options_.voxel_size - Eigen::Vector3d::Constant(0.5);  // voxel-centre grid
  const Eigen::Vector3d lower = g.array().floor();
  const Eigen::Vector3d f = g - lower;
  const Eigen::Vector3i base = lower.cast<int>();
  double sdf = 0, w = 0;
  for (int c = 0; c < 8; ++c) {
    const Eigen::Vector3i o(c & 1, (c >> 1) & 1, (c >> 2) & 1);
    const TsdfVoxel* v = FindVoxel(base + o);
    if (!v || v->weight <= 0) return false;
    const double t = (o.x() ? f.x() : 1 - f.x()) * (o.y() ? f.y() : 1 - f.y()) * (o.z() ? f.z() : 1 - f.z());
    sdf += t * v->tsdf;
    w += t * v->weight;
  }
  if (sdf_m) *sdf_m = sdf * options_.TruncationM();
  if (weight) *weight = w;
  return true;
}

// Layout (little-endian, as the x86-64 / arm64 hosts we run on): magic, u32 version, the options,
// u64 block count, per block i32 x y z then its voxels (f32 tsdf, f32 weight, u16 r g b), x fastest;
// last the 16-byte digest (high, low) of all preceding bytes.
std::string TsdfVolume::Serialize() const {
  std::vector<Key> sorted = keys_;
  std::sort(sorted.begin(), sorted.end());
  std::string out;
  out.reserve(128 + sorted.size() * (12 + voxels_per_block_ * kSerialVoxelBytes));
  out.append(kMagic, sizeof(kMagic));
  Put(&out, kVersion);
  Put(&out, options_.voxel_size);
  Put(&out, options_.truncation);
  Put(&out, options_.max_depth);
  Put(&out, options_.min_depth);
  Put(&out, int32_t{options_.block_size});
  Put(&out, uint8_t{options_.colour});
  Put(&out, static_cast<uint32_t>(options_.weighting.size()));
  out.append(options_.weighting);
  Put(&out, options_.max_weight);
  Put(&out, int32_t{options_.pixel_stride});
  Put(&out, static_cast<uint64_t>(sorted.size()));
  for (Key key : sorted) {
    const Eigen::Vector3i b = Unpack(key);
    for (int i = 0; i < 3; ++i) Put(&out, int32_t{b[i]});
    const TsdfVoxel* voxels = Find(key);
    for (int i = 0; i < voxels_per_block_; ++i) {
      Put(&out, voxels[i].tsdf);
      Put(&out, voxels[i].weight);
      for (uint16_t c : voxels[i].rgb) Put(&out, c);
    }
  }
  AppendDigest(&out);
  return out;
}

bool TsdfVolume::Deserialize(std::string_view blob, TsdfVolume* out, std::string* error) {
  const auto fail = [&](const std::string& why) {
    if (error) *error = "TSDF blob: " + why;
    return false;
  };
  if (blob.size() < sizeof(kMagic) + sizeof(uint32_t) + 16) return fail("truncated");
  if (std::memcmp(blob.data(), kMagic, sizeof(kMagic)) != 0) return fail("bad magic (not an RTSD blob)");
  Reader reader(blob.substr(sizeof(kMagic)));
  uint32_t version = 0;
  reader.Get(&version);
  if (version != kVersion) return fail("unsupported version " + std::to_string(version));
  if (!HasValidDigest(blob)) return fail("checksum mismatch (truncated or corrupt)");

  reader = Reader(blob.substr(sizeof(kMagic) + sizeof(uint32_t), blob.size() - sizeof(kMagic) - sizeof(uint32_t) - 16));
  TsdfOptions o;
  int32_t block_size = 0, pixel_stride = 0;
  uint8_t colour = 0;
  uint64_t count = 0;
  if (!(reader.Get(&o.voxel_size) && reader.Get(&o.truncation) && reader.Get(&o.max_depth) &&
        reader.Get(&o.min_depth) && reader.Get(&block_size) && reader.Get(&colour) && reader.GetString(&o.weighting) &&
        reader.Get(&o.max_weight) && reader.Get(&pixel_stride) && reader.Get(&count)))
    return fail("truncated header");
  o.block_size = block_size, o.pixel_stride = pixel_stride, o.colour = colour != 0;
  try {
    o.Check();
  } catch (const OptionError& e) {
    return fail("bad option " + e.key() + ": " + e.what());
  }
  TsdfVolume volume(o);
  const size_t block_bytes = 12 + volume.voxels_per_block_ * kSerialVoxelBytes;
  if (count > reader.remaining() / block_bytes || reader.remaining() != count * block_bytes)
    return fail("block count does not match the size");
  Key previous = 0;
  for (uint64_t n = 0; n < count; ++n) {
    Eigen::Vector3i b = Eigen::Vector3i::Zero();
    for (int i = 0; i < 3; ++i) reader.Get(&b[i]);
    Key key;
    if (!Pack(b, &key) || (n > 0 && key <= previous)) return fail("block keys out of range or not sorted");
    previous = key;
    TsdfVoxel* voxels = volume.Allocate(key);
    for (int i = 0; i < volume.voxels_per_block_; ++i) {
      reader.Get(&voxels[i].tsdf);
      reader.Get(&voxels[i].weight);
      for (uint16_t& c : voxels[i].rgb) reader.Get(&c);
    }
  }
  *out = std::move(volume);
  return true;
}

}  // namespace recon
