#include "stages/export/octomap_writer.h"

#include <octomap/ColorOcTree.h>
#include <octomap/OcTree.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <sstream>
#include <stdexcept>
#include <unordered_map>
#include <utility>
#include <vector>

namespace recon {

void OctoMapOptions::Describe(OptionVisitor& v) {
  v.Field("resolution", &resolution, Range(0.001, 10).Doc("voxel edge at the finest level, m"));
  v.Field("max_range", &max_range, Range(0.01, 1000).Doc("longer measurements only clear free space to here, m"));
  v.Field("pixel_stride", &pixel_stride, Range(1, 64).Doc("cast the rays of every n-th pixel in u and v"));
  v.Field("prob_hit", &prob_hit, Range(0.5, 1).OpenMin().OpenMax().Doc("P(occupied) of a voxel holding an endpoint (> 0.5)"));
  v.Field("prob_miss", &prob_miss, Range(0, 0.5).OpenMin().OpenMax().Doc("P(occupied) of a voxel a ray passes through (< 0.5)"));
  v.Field("clamp_min", &clamp_min, Range(0, 1).Doc("lower clamping bound of the occupancy probability"));
  v.Field("clamp_max", &clamp_max, Range(0, 1).Doc("upper clamping bound of the occupancy probability"));
  v.Field("occupancy_threshold", &occupancy_threshold,
          Range(0, 1).OpenMin().OpenMax().Doc("P(occupied) above which a voxel is occupied"));
  v.Field("discretize", &discretize, Any().Doc("one ray per endpoint voxel instead of per pixel (faster)"));
  v.Field("colour", &colour, Any().Doc("also build the coloured tree written as .ot"));
}

void OctoMapOptions::Check() const {
  CheckSpecs(*this);
  if (!(clamp_min > 0 && clamp_min < occupancy_threshold))
    throw OptionError("clamp_min", "must be in (0, occupancy_threshold)");
  if (!(clamp_max > occupancy_threshold && clamp_max < 1))
    throw OptionError("clamp_max", "must be in (occupancy_threshold, 1)");
}

namespace {

// Sum of the colours of the endpoints that fell into one voxel.
struct ColourSum {
  uint64_t r = 0, g = 0, b = 0, n = 0;
  void Add(const ColourSum& o) {
    r += o.r;
    g += o.g;
    b += o.b;
    n += o.n;
  }
};

template <class Tree>
void Configure(const OctoMapOptions& o, Tree* tree) {
  tree->setProbHit(o.prob_hit);
  tree->setProbMiss(o.prob_miss);
  tree->setClampingThresMin(o.clamp_min);
  tree->setClampingThresMax(o.clamp_max);
  tree->setOccupancyThres(o.occupancy_threshold);
}

bool SameCamera(const Intrinsics& a, const Intrinsics& b) {
  return a.width == b.width && a.height == b.height && a.fx == b.fx && a.fy == b.fy && a.cx == b.cx &&
         a.cy == b.cy && a.dist == b.dist;
}

// Normalised image coordinates (x/z, y/z) of pixel (u, v), distortion removed with the fixed-point
// iteration OpenCV's undistortPoints uses (Brown-Conrady k1 k2 p1 p2 k3).
Eigen::Vector2d Normalised(const Intrinsics& k, double u, double v) {
  const double x0 = (u - k.cx) / k.fx, y0 = (v - k.cy) / k.fy;
  if (!k.HasDistortion()) return {x0, y0};
  const auto& d = k.dist;
  double x = x0, y = y0;
  for (int i = 0; i < 20; ++i) {
    const double r2 = x * x + y * y;
    const double radial = 1 + ((d[4] * r2 + d[1]) * r2 + d[0]) * r2;
    const double dx = 2 * d[2] * x * y + d[3] * (r2 + 2 * x * x);
    const double dy = d[2] * (r2 + 2 * y * y) + 2 * d[3] * x * y;
    x = (x0 - dx) / radial;
    y = (y0 - dy) / radial;
  }
  return {x, y};
}

// A set of octree keys for one frame's update: open addressing over packed 48-bit keys, cleared in
// O(1) by a generation stamp, its memory kept from frame to frame (OctoMap's KeySet allocates a node
// per key: ~40% of the insertion's time went to malloc, free and rehashing).
class FrameKeySet {
 public:
  void Clear() {
    if (++generation_ == 0) {  // the stamps wrapped around: forget every slot once
      std::fill(stamps_.begin(), stamps_.end(), 0u);
      generation_ = 1;
    }
    size_ = 0;
  }
  // True when the key was not in the set yet.
  bool Insert(const octomap::OcTreeKey& key) {
    if (2 * (size_ + 1) > slots_.size()) Grow();
    return Place(Pack(key));
  }
  bool Contains(const octomap::OcTreeKey& key) const {
    if (slots_.empty()) return false;
    const uint64_t packed = Pack(key);
    for (size_t i = Slot(packed);; i = (i + 1) & mask_) {
      if (stamps_[i] != generation_) return false;
      if (slots_[i] == packed) return true;
    }
  }

 private:
  static uint64_t Pack(const octomap::OcTreeKey& k) {
    return uint64_t{k[0]} | (uint64_t{k[1]} << 16) | (uint64_t{k[2]} << 32);
  }
  size_t Slot(uint64_t packed) const { return static_cast<size_t>((packed * 0x9E3779B97F4A7C15ULL) >> shift_); }
  bool Place(uint64_t packed) {
    for (size_t i = Slot(packed);; i = (i + 1) & mask_) {
      if (stamps_[i] != generation_) {
        stamps_[i] = generation_;
        slots_[i] = packed;
        ++size_;
        return true;
      }
      if (slots_[i] == packed) return false;
    }
  }
  void Grow() {
    std::vector<uint64_t> old_slots = std::move(slots_);
    std::vector<uint32_t> old_stamps = std::move(stamps_);
    const uint32_t old_generation = generation_;
    const size_t capacity = old_slots.empty() ? (size_t{1} << 16) : 2 * old_slots.size();
    slots_.assign(capacity, 0);
    stamps_.assign(capacity, 0);
    mask_ = capacity - 1;
    shift_ = 64;
    for (size_t c = capacity; c > 1; c >>= 1) --shift_;
    generation_ = 1;
    size_ = 0;
    for (size_t i = 0; i < old_slots.size(); ++i)
      if (old_stamps[i] == old_generation) Place(old_slots[i]);
  }

  std::vector<uint64_t> slots_;
  std::vector<uint32_t> stamps_;
  uint32_t generation_ = 1;
  size_t size_ = 0, mask_ = 0;
  int shift_ = 64;
};

}  // namespace

struct OctoMapBuilder::Trees {
  explicit Trees(const OctoMapOptions& o) : tree(o.resolution) { Configure(o, &tree); }

  // The pixels sampled at the stride and their normalised coordinates, for the last camera seen.
  struct Sample {
    int u, v;
    Eigen::Vector2d xy;
  };
  void PrepareSamples(const Intrinsics& camera, int stride) {
    if (!samples.empty() && SameCamera(camera, sampled_camera)) return;
    samples.clear();
    for (int v = stride / 2; v < camera.height; v += stride)
      for (int u = stride / 2; u < camera.width; u += stride) samples.push_back({u, v, Normalised(camera, u, v)});
    sampled_camera = camera;
  }

  // One tree serves both files. A ColorOcTreeNode is as large as an OcTreeNode (the colour fills
  // padding), its occupancy updates and pruning are the OcTree's (pruning ignores colour), and the
  // .bt binary format holds occupancy only, so a second, colourless tree would only double the cost.
  octomap::ColorOcTree tree;
  std::unordered_map<octomap::OcTreeKey, ColourSum, octomap::OcTreeKey::KeyHash> colours;
  std::vector<Sample> samples;
  Intrinsics sampled_camera;
  int frames = 0;
  size_t rays = 0;
  // One frame's update, reused: the cells rays pass through and the endpoint cells.
  octomap::KeyRay ray;
  FrameKeySet free_set, occupied_set;
  std::vector<octomap::OcTreeKey> free_list, occupied_list;
  // Leaves are updated lazily (inner nodes and pruning skipped: a third of the insertion's time);
  // Settle() brings the inner nodes up to date and prunes before anything reads the tree. Leaf
  // values do not depend on it, and a fully pruned tree is unique for given leaves.
  bool settled = true;
  void Settle() {
    if (settled) return;
    tree.updateInnerOccupancy();
    tree.prune();
    settled = true;
  }
};

OctoMapBuilder::OctoMapBuilder(const OctoMapOptions& options) : options_(options) {
  options_.Check();
  trees_ = std::make_unique<Trees>(options_);
}

OctoMapBuilder::~OctoMapBuilder() = default;
OctoMapBuilder::OctoMapBuilder(OctoMapBuilder&&) noexcept = default;
OctoMapBuilder& OctoMapBuilder::operator=(OctoMapBuilder&&) noexcept = default;

void OctoMapBuilder::Insert(const cv::Mat& depth, const cv::Mat& bgr, const Intrinsics& camera,
                            const Eigen::Isometry3d& world_from_cam) {
  if (depth.type() != CV_32FC1) throw std::invalid_argument("OctoMapBuilder::Insert: depth must be CV_32FC1 (m)");
  if (depth.cols != camera.width || depth.rows != camera.height)
    throw std::invalid_argument("OctoMapBuilder::Insert: depth is " + std::to_string(depth.cols) + "x" +
                                std::to_string(depth.rows) + ", the camera " + std::to_string(camera.width) + "x" +
                                std::to_string(camera.height));
  const bool with_colour = options_.colour && !bgr.empty();
  if (!bgr.empty() && (bgr.type() != CV_8UC3 || bgr.size() != depth.size()))
    throw std::invalid_argument("OctoMapBuilder::Insert: colour must be CV_8UC3 of the depth's size (or empty)");

  Trees& t = *trees_;
  t.PrepareSamples(camera, options_.pixel_stride);
  octomap::Pointcloud cloud;
  cloud.reserve(t.samples.size());
  std::vector<cv::Vec3b> point_bgr;
  if (with_colour) point_bgr.reserve(t.samples.size());
  for (const Trees::Sample& s : t.samples) {
    const float z = depth.at<float>(s.v, s.u);
    if (!(z > 0) || !std::isfinite(z)) continue;
    const Eigen::Vector3d p = world_from_cam * Eigen::Vector3d(s.xy.x() * z, s.xy.y() * z, z);
    cloud.push_back(static_cast<float>(p.x()), static_cast<float>(p.y()), static_cast<float>(p.z()));
    if (with_colour) point_bgr.push_back(bgr.at<cv::Vec3b>(s.v, s.u));
  }
  const Eigen::Vector3d c = world_from_cam.translation();
  const octomap::point3d origin(static_cast<float>(c.x()), static_cast<float>(c.y()), static_cast<float>(c.z()));
  octomap::OcTreeKey origin_key;
  if (!t.tree.coordToKeyChecked(origin, origin_key))
    throw std::invalid_argument("OctoMapBuilder::Insert: the camera centre is outside the octree's range");

  // The cells to update: OctoMap's computeUpdate (without a bounding box), with reusable sets. A
  // measurement within max_range clears the cells up to its endpoint and marks the endpoint's cell
  // occupied; a longer one clears along its ray up to max_range. Occupied wins over free.
  t.free_set.Clear();
  t.occupied_set.Clear();
  t.free_list.clear();
  t.occupied_list.clear();
  auto add_free = [&](const octomap::point3d& end) {
    if (!t.tree.computeRayKeys(origin, end, t.ray)) return;
    for (const octomap::OcTreeKey& key : t.ray)
      if (t.free_set.Insert(key)) t.free_list.push_back(key);
  };
  if (options_.discretize) {
    octomap::KeySet free_keys, occupied_keys;
    t.tree.computeDiscreteUpdate(cloud, origin, free_keys, occupied_keys, options_.max_range);
    for (const octomap::OcTreeKey& key : free_keys) t.free_list.push_back(key);
    for (const octomap::OcTreeKey& key : occupied_keys)
      if (t.occupied_set.Insert(key)) t.occupied_list.push_back(key);
  } else {
    const double max_range = options_.max_range;
    for (size_t i = 0; i < cloud.size(); ++i) {
      const octomap::point3d& p = cloud[i];
      if (max_range < 0.0 || (p - origin).norm() <= max_range) {
        add_free(p);
        octomap::OcTreeKey key;
        if (t.tree.coordToKeyChecked(p, key) && t.occupied_set.Insert(key)) t.occupied_list.push_back(key);
      } else {
        const octomap::point3d direction = (p - origin).normalized();
        add_free(origin + direction * static_cast<float>(max_range));
      }
    }
  }
  // Every cell gets one update per frame, so the order of the updates does not matter (and it is
  // the same for the same input anyway). Lazy: see Trees::Settle.
  t.settled = false;
  for (const octomap::OcTreeKey& key : t.free_list)
    if (!t.occupied_set.Contains(key)) t.tree.updateNode(key, false, /*lazy_eval=*/true);
  for (const octomap::OcTreeKey& key : t.occupied_list) t.tree.updateNode(key, true, /*lazy_eval=*/true);
  if (with_colour) {
    // Only endpoints that became occupied this frame (within max_range, inside the tree) add colour.
    for (size_t i = 0; i < cloud.size(); ++i) {
      octomap::OcTreeKey key;
      if (!t.tree.coordToKeyChecked(cloud[i], key) || !t.occupied_set.Contains(key)) continue;
      ColourSum& sum = t.colours[key];
      sum.b += point_bgr[i][0];
      sum.g += point_bgr[i][1];
      sum.r += point_bgr[i][2];
      sum.n += 1;
    }
  }
  ++t.frames;
  t.rays += cloud.size();
}

std::string OctoMapBuilder::EncodeBt(size_t* nodes) const {
  trees_->Settle();
  // The maximum-likelihood map without copying the tree (OctoMap's node copy constructor slices
  // derived node types): the binary format itself stores only free / occupied per leaf, so reading
  // it back gives the ML tree, which is then pruned and written again.
  // (The data alone, without the file header: OctoMap's header reader logs to stdout.)
  std::stringstream raw(std::ios::in | std::ios::out | std::ios::binary);
  octomap::OcTree ml(options_.resolution);
  Configure(options_, &ml);
  if (trees_->tree.size() > 0) {
    trees_->tree.writeBinaryData(raw);
    ml.readBinaryData(raw);
    if (!raw) throw std::runtime_error("OctoMapBuilder::EncodeBt: OctoMap failed to re-read its map");
    ml.prune();
  }
  // The .bt header written here rather than by writeBinaryConst, which prints " done." on stderr:
  // the same lines (OctoMap's binary file header, then id, size, res, data), then OctoMap's data.
  std::ostringstream out(std::ios::binary);
  out << "# Octomap OcTree binary file\n# (written by recon)\nid " << ml.getTreeType() << "\nsize " << ml.size()
      << "\nres " << ml.getResolution() << "\ndata\n";
  ml.writeBinaryData(out);
  if (!out) throw std::runtime_error("OctoMapBuilder::EncodeBt: OctoMap failed to write");
  if (nodes) *nodes = ml.size();
  return out.str();
}

std::string OctoMapBuilder::EncodeOt(size_t* nodes) const {
  trees_->Settle();
  // Colours are derived data: every leaf is (re)coloured from the sums alone, so the file does not
  // depend on earlier calls. A pruned leaf holds many finest-level voxels and gets the mean over all
  // of them; integer sums make that independent of the order the hash maps are visited in. Pruning
  // ignores colours, so refreshing them never changes the tree's structure or occupancy.
  octomap::ColorOcTree& tree = trees_->tree;
  std::unordered_map<const octomap::ColorOcTreeNode*, ColourSum> per_leaf;
  for (const auto& [key, sum] : trees_->colours)
    if (const octomap::ColorOcTreeNode* leaf = tree.search(key)) per_leaf[leaf].Add(sum);
  for (auto it = tree.begin_leafs(), end = tree.end_leafs(); it != end; ++it) {
    const auto found = per_leaf.find(&*it);
    if (found == per_leaf.end()) {
      it->setColor(255, 255, 255);  // OctoMap's "no colour"
      continue;
    }
    const ColourSum& s = found->second;
    it->setColor(static_cast<uint8_t>((s.r + s.n / 2) / s.n), static_cast<uint8_t>((s.g + s.n / 2) / s.n),
                 static_cast<uint8_t>((s.b + s.n / 2) / s.n));
  }
  tree.updateInnerOccupancy();  // inner nodes: the average colour of their children (occupancy unchanged)
  std::ostringstream out(std::ios::binary);
  if (!tree.write(out)) throw std::runtime_error("OctoMapBuilder::EncodeOt: OctoMap failed to write");
  if (nodes) *nodes = tree.size();
  return out.str();
}

void OctoMapBuilder::ForEachLeaf(const std::function<void(const OctoLeaf&)>& visit) const {
  trees_->Settle();
  const octomap::ColorOcTree& tree = trees_->tree;
  for (auto it = tree.begin_leafs(), end = tree.end_leafs(); it != end; ++it) {
    OctoLeaf leaf;
    const octomap::point3d c = it.getCoordinate();
    leaf.centre = Eigen::Vector3d(c.x(), c.y(), c.z());
    leaf.size = it.getSize();
    leaf.occupied = tree.isNodeOccupied(*it);
    visit(leaf);
  }
}

std::vector<Eigen::Vector3d> OctoMapBuilder::OccupiedVoxelCentres() const {
  const double res = options_.resolution;
  std::vector<Eigen::Vector3d> centres;
  ForEachLeaf([&](const OctoLeaf& leaf) {
    if (!leaf.occupied) return;
    const int n = static_cast<int>(std::lround(leaf.size / res));
    const Eigen::Vector3d corner = leaf.centre - Eigen::Vector3d::Constant(leaf.size / 2);
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j)
        for (int k = 0; k < n; ++k) centres.push_back(corner + res * Eigen::Vector3d(i + 0.5, j + 0.5, k + 0.5));
  });
  return centres;
}

OctoMapStats OctoMapBuilder::Stats() const {
  trees_->Settle();
  OctoMapStats s;
  s.frames = trees_->frames;
  s.rays = trees_->rays;
  s.nodes = trees_->tree.size();
  s.leaves = trees_->tree.getNumLeafNodes();
  ForEachLeaf([&](const OctoLeaf& leaf) { s.occupied_leaves += leaf.occupied ? 1 : 0; });
  return s;
}

}  // namespace recon
