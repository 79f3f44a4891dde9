#include "stages/export/marching_cubes.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <tuple>

#include "pipeline/core/hash.h"
#include "stages/export/mesh_cleanup.h"

namespace recon {

void MeshOptions::Describe(OptionVisitor& v) {
  v.Field("min_weight", &min_weight, Range(0, 1e9).Doc("voxels with less accumulated weight are unobserved"));
  v.Field("min_component_triangles", &min_component_triangles,
          Range(0, 1e9).Doc("connected components with fewer triangles are removed; 0: keep all"));
}

void MeshOptions::Check() const {
  CheckSpecs(*this);
}

namespace mc {

int EdgeCorner(int e) {
  const int a = e / 4, k = e % 4;
  return ((k & 1) << ((a + 1) % 3)) | (((k >> 1) & 1) << ((a + 2) % 3));
}

namespace {

// The cube edge joining two corners that differ in one coordinate.
int EdgeBetween(int c0, int c1) {
  const int diff = c0 ^ c1;
  const int a = diff == 1 ? 0 : diff == 2 ? 1 : 2;
  const int lower = c0 & c1;
  return 4 * a + ((lower >> ((a + 1) % 3)) & 1) + 2 * ((lower >> ((a + 2) % 3)) & 1);
}

// Whether two cube edges lie on a common face (face = axis and side).
bool ShareFace(int e0, int e1) {
  for (int f0 = 0; f0 < 2; ++f0)
    for (int f1 = 0; f1 < 2; ++f1) {
      const int a0 = (EdgeAxis(e0) + 1 + f0) % 3, a1 = (EdgeAxis(e1) + 1 + f1) % 3;
      if (a0 == a1 && ((EdgeCorner(e0) >> a0) & 1) == ((EdgeCorner(e1) >> a1) & 1)) return true;
    }
  return false;
}

}  // namespace

CaseTable BuildCaseTable() {
  CaseTable table;
  for (int inside_mask = 0; inside_mask < 256; ++inside_mask) {
    table.first.push_back(static_cast<int>(table.edges.size()));
    // next[e]: the crossing edge that follows e on the surface loop through the cube's faces.
    std::array<int, 12> next;
    next.fill(-1);
    for (int a = 0; a < 3; ++a) {
      for (int side = 0; side < 2; ++side) {
        const int b = (a + 1) % 3, c = (a + 2) % 3;
        // The face's corners counter-clockwise about its outward normal (+a for side 1, -a for side 0).
        std::array<int, 4> ring;
        const int pb[4] = {0, 1, 1, 0}, pc[4] = {0, 0, 1, 1};
        for (int i = 0; i < 4; ++i) ring[i] = (side << a) | (pb[i] << b) | (pc[i] << c);
        if (side == 0) std::reverse(ring.begin(), ring.end());
        const auto inside = [&](int i) { return ((inside_mask >> ring[(i + 4) % 4]) & 1) != 0; };
        for (int i = 0; i < 4; ++i) {
          if (!inside(i) || inside(i - 1)) continue;  // not the start of a run of inside corners
          int j = i;
          while (inside(j + 1)) j = (j + 1) % 4;
          next[EdgeBetween(ring[(i + 3) % 4], ring[i])] = EdgeBetween(ring[j], ring[(j + 1) % 4]);
        }
      }
    }
    std::array<bool, 12> done{};
    for (int e = 0; e < 12; ++e) {
      if (next[e] < 0 || done[e]) continue;
      std::vector<int> loop;
      for (int x = e; !done[x]; x = next[x]) {
        done[x] = true;
        loop.push_back(x);
      }
      // Fan from the first vertex whose diagonals all cross the cube's interior: a diagonal lying in
      // a face could be produced by the neighbour across that face too (a non-manifold edge).
      const int n = static_cast<int>(loop.size());
      int apex = 0;
      for (int r = 0; r < n; ++r) {
        bool inner = true;
        for (int k = 2; k + 1 < n && inner; ++k) inner = !ShareFace(loop[r], loop[(r + k) % n]);
        if (inner) {  // one always exists for the 256 cases
          apex = r;
          break;
        }
      }
      for (int k = 1; k + 1 < n; ++k) table.edges.push_back({loop[apex], loop[(apex + k) % n], loop[(apex + k + 1) % n]});
    }
  }
  table.first.push_back(static_cast<int>(table.edges.size()));
  return table;
}

}  // namespace mc

namespace {

using Rgb8 = Eigen::Matrix<uint8_t, 3, 1>;

// A block's voxels with a one-voxel margin below and a two-voxel margin above, read from up to 27
// blocks: cells and gradients at the block's upper faces need the neighbours' voxels.
class PaddedBlock {
 public:
  explicit PaddedBlock(int block_size)
      : bs_(block_size), side_(block_size + 3), voxels_(static_cast<size_t>(side_) * side_ * side_) {}

  void Load(const TsdfVolume& volume, const Eigen::Vector3i& block) {
    std::array<const TsdfVoxel*, 27> around;
    for (int n = 0; n < 27; ++n)
      around[n] = volume.FindBlock(block + Eigen::Vector3i(n % 3 - 1, (n / 3) % 3 - 1, n / 9 - 1));
    const TsdfVoxel empty;
    const auto split = [&](int l, int* local) {  // local coordinate -> neighbour offset 0..2
      const int o = l < 0 ? 0 : l >= bs_ ? 2 : 1;
      *local = l - (o - 1) * bs_;
      return o;
    };
    for (int z = -1; z <= bs_ + 1; ++z)
      for (int y = -1; y <= bs_ + 1; ++y)
        for (int x = -1; x <= bs_ + 1; ++x) {
          int lx, ly, lz;
          const int n = split(x, &lx) + 3 * split(y, &ly) + 9 * split(z, &lz);
          voxels_[Index(x, y, z)] = around[n] ? around[n][lx + bs_ * (ly + bs_ * lz)] : empty;
        }
  }
  const TsdfVoxel& At(int x, int y, int z) const { return voxels_[Index(x, y, z)]; }

 private:
  size_t Index(int x, int y, int z) const { return (x + 1) + side_ * ((y + 1) + static_cast<size_t>(side_) * (z + 1)); }

  int bs_, side_;
  std::vector<TsdfVoxel> voxels_;
};

// What one block contributes: the vertices on the grid edges it owns (those starting at its voxels),
// and its cells' triangles as references to edges that may belong to the 7 blocks above it.
struct BlockMesh {
  std::vector<int32_t> edge_ids;  // owned crossing edges, increasing: 3 * local voxel index + axis
  std::vector<Eigen::Vector3f> positions, normals;
  std::vector<Rgb8> colours;
  std::vector<uint32_t> refs;     // 3 per triangle: owner code (dx | dy << 1 | dz << 2) << 24 | edge id
  std::array<int, 8> owners{};    // sorted-list index of block + owner code offset, -1 when absent
};

class Mesher {
 public:
  Mesher(const TsdfVolume& volume, const MeshOptions& options, const mc::CaseTable& table)
      : table_(table), min_weight_(options.min_weight), bs_(volume.options().block_size),
        voxel_size_(volume.options().voxel_size), colour_(volume.options().colour) {}

  bool Observed(const TsdfVoxel& v) const { return v.weight > 0 && v.weight >= min_weight_; }

  // Central differences of the TSDF at a voxel, one-sided where a neighbour is unobserved.
  Eigen::Vector3d Gradient(const PaddedBlock& pad, int x, int y, int z) const {
    Eigen::Vector3d g = Eigen::Vector3d::Zero();
    const double t = pad.At(x, y, z).tsdf;
    for (int a = 0; a < 3; ++a) {
      const int dx = a == 0, dy = a == 1, dz = a == 2;
      const TsdfVoxel& hi = pad.At(x + dx, y + dy, z + dz);
      const TsdfVoxel& lo = pad.At(x - dx, y - dy, z - dz);
      if (Observed(hi) && Observed(lo)) g[a] = 0.5 * (hi.tsdf - lo.tsdf);
      else if (Observed(hi)) g[a] = hi.tsdf - t;
      else if (Observed(lo)) g[a] = t - lo.tsdf;
    }
    return g;
  }

  void Vertices(const PaddedBlock& pad, const Eigen::Vector3i& block, BlockMesh* out) const {
    const Eigen::Vector3d base = (block * bs_).cast<double>() + Eigen::Vector3d::Constant(0.5);
    for (int z = 0; z < bs_; ++z)
      for (int y = 0; y < bs_; ++y)
        for (int x = 0; x < bs_; ++x)
          for (int a = 0; a < 3; ++a) {
            const int dx = a == 0, dy = a == 1, dz = a == 2;
            const TsdfVoxel& v0 = pad.At(x, y, z);
            const TsdfVoxel& v1 = pad.At(x + dx, y + dy, z + dz);
            if (!Observed(v0) || !Observed(v1) || (v0.tsdf < 0) == (v1.tsdf < 0)) continue;
            const double t = v0.tsdf / (static_cast<double>(v0.tsdf) - v1.tsdf);  // zero crossing on the edge
            Eigen::Vector3d p = base + Eigen::Vector3d(x, y, z);
            p[a] += t;
            Eigen::Vector3d n = (1 - t) * Gradient(pad, x, y, z) + t * Gradient(pad, x + dx, y + dy, z + dz);
            if (!(n.norm() > 0)) n = Eigen::Vector3d::Unit(a) * (v1.tsdf > v0.tsdf ? 1 : -1);
            out->edge_ids.push_back((x + bs_ * (y + bs_ * z)) * 3 + a);
            out->positions.push_back((p * voxel_size_).cast<float>());
            out->normals.push_back(n.normalized().cast<float>());
            if (colour_) {
              const Eigen::Vector3f c = (1 - t) * v0.Rgb() + t * v1.Rgb();
              out->colours.push_back((c.array() + 0.5f).min(255.0f).cast<uint8_t>().matrix());
            }
          }
  }

  void Cells(const PaddedBlock& pad, BlockMesh* out) const {
    for (int z = 0; z < bs_; ++z)
      for (int y = 0; y < bs_; ++y)
        for (int x = 0; x < bs_; ++x) {
          int mask = 0;
          bool observed = true;
          for (int c = 0; c < 8 && observed; ++c) {
            const TsdfVoxel& v = pad.At(x + (c & 1), y + ((c >> 1) & 1), z + ((c >> 2) & 1));
            observed = Observed(v);
            mask |= (v.tsdf < 0) << c;
          }
          if (!observed || mask == 0 || mask == 255) continue;
          for (int tri = table_.first[mask]; tri < table_.first[mask + 1]; ++tri)
            for (int e : table_.edges[tri]) {
              const int corner = mc::EdgeCorner(e);
              int p[3] = {x + (corner & 1), y + ((corner >> 1) & 1), z + ((corner >> 2) & 1)};
              uint32_t code = 0;
              for (int k = 0; k < 3; ++k)
                if (p[k] == bs_) code |= 1u << k, p[k] = 0;
              out->refs.push_back(code << 24 | static_cast<uint32_t>((p[0] + bs_ * (p[1] + bs_ * p[2])) * 3 + mc::EdgeAxis(e)));
            }
        }
  }

 private:
  const mc::CaseTable& table_;
  double min_weight_;
  int bs_;
  double voxel_size_;
  bool colour_;
};

bool KeyLess(const Eigen::Vector3i& a, const Eigen::Vector3i& b) {
  return std::tie(a.x(), a.y(), a.z()) < std::tie(b.x(), b.y(), b.z());
}

}  // namespace

Mesh ExtractMesh(const TsdfVolume& volume, const MeshOptions& options) {
  Mesh mesh = ExtractSurface(volume, options);
  FinishMesh(options, &mesh);
  return mesh;
}

void FinishMesh(const MeshOptions& options, Mesh* surface) {
  options.Check();
  RemoveSmallComponents(surface, options.min_component_triangles);
}

namespace {

constexpr char kMeshMagic[4] = {'R', 'M', 'S', 'H'};
constexpr uint32_t kMeshVersion = 1;

template <class T>
void AppendArray(std::string* out, const std::vector<T>& v) {
  const uint64_t n = v.size();
  out->append(reinterpret_cast<const char*>(&n), sizeof(n));
  if (n) out->append(reinterpret_cast<const char*>(v.data()), n * sizeof(T));
}

template <class T>
bool ReadArray(std::string_view bytes, size_t* at, std::vector<T>* v) {
  uint64_t n = 0;
  if (bytes.size() - *at < sizeof(n)) return false;
  std::memcpy(&n, bytes.data() + *at, sizeof(n));
  *at += sizeof(n);
  if (n > (bytes.size() - *at) / sizeof(T)) return false;
  v->resize(static_cast<size_t>(n));
  if (n) std::memcpy(static_cast<void*>(v->data()), bytes.data() + *at, static_cast<size_t>(n) * sizeof(T));
  *at += static_cast<size_t>(n) * sizeof(T);
  return true;
}

}  // namespace

std::string EncodeMesh(const Mesh& mesh) {
  static_assert(sizeof(Eigen::Vector3f) == 12 && sizeof(Eigen::Vector3i) == 12 &&
                sizeof(Eigen::Matrix<uint8_t, 3, 1>) == 3);
  std::string out(kMeshMagic, 4);
  out.append(reinterpret_cast<const char*>(&kMeshVersion), sizeof(kMeshVersion));
  AppendArray(&out, mesh.vertices);
  AppendArray(&out, mesh.normals);
  AppendArray(&out, mesh.colours);
  AppendArray(&out, mesh.triangles);
  AppendDigest(&out);
  return out;
}

bool DecodeMesh(std::string_view bytes, Mesh* mesh, std::string* error) {
  const auto fail = [&](const char* why) {
    if (error) *error = std::string("mesh blob: ") + why;
    return false;
  };
  if (bytes.size() < 4 + 4 + 16) return fail("truncated");
  if (std::memcmp(bytes.data(), kMeshMagic, 4) != 0) return fail("bad magic (not an RMSH blob)");
  uint32_t version = 0;
  std::memcpy(&version, bytes.data() + 4, 4);
  if (version != kMeshVersion) return fail("unsupported version");
  if (!HasValidDigest(bytes)) return fail("checksum mismatch (corrupted)");
  const size_t payload = bytes.size() - 16;
  const std::string_view body = bytes.substr(0, payload);
  Mesh m;
  size_t at = 8;
  if (!ReadArray(body, &at, &m.vertices) || !ReadArray(body, &at, &m.normals) || !ReadArray(body, &at, &m.colours) ||
      !ReadArray(body, &at, &m.triangles) || at != payload)
    return fail("arrays do not match the blob's size");
  const int nv = static_cast<int>(m.vertices.size());
  if ((!m.normals.empty() && m.normals.size() != m.vertices.size()) ||
      (!m.colours.empty() && m.colours.size() != m.vertices.size()))
    return fail("per-vertex arrays differ in length");
  for (const Eigen::Vector3i& t : m.triangles)
    if ((t.array() < 0).any() || (t.array() >= nv).any()) return fail("triangle index out of range");
  *mesh = std::move(m);
  return true;
}

Mesh ExtractSurface(const TsdfVolume& volume, const MeshOptions& options) {
  options.Check();
  const mc::CaseTable table = mc::BuildCaseTable();
  const std::vector<Eigen::Vector3i> keys = volume.SortedBlockKeys();
  const Mesher mesher(volume, options, table);
  const int bs = volume.options().block_size;

  // Pass 1, per block: owned vertices and edge references of the triangles.
  std::vector<BlockMesh> blocks(keys.size());
  tbb::parallel_for(tbb::blocked_range<size_t>(0, keys.size(), 8), [&](const tbb::blocked_range<size_t>& r) {
    PaddedBlock pad(bs);
    for (size_t i = r.begin(); i != r.end(); ++i) {
      pad.Load(volume, keys[i]);
      mesher.Vertices(pad, keys[i], &blocks[i]);
      mesher.Cells(pad, &blocks[i]);
      for (int code = 0; code < 8; ++code) {
        const Eigen::Vector3i key = keys[i] + Eigen::Vector3i(code & 1, (code >> 1) & 1, (code >> 2) & 1);
        const auto it = std::lower_bound(keys.begin(), keys.end(), key, KeyLess);
        blocks[i].owners[code] = it != keys.end() && *it == key ? static_cast<int>(it - keys.begin()) : -1;
      }
    }
  });

  // Vertex numbering in sorted block order.
  std::vector<size_t> first_vertex(keys.size() + 1, 0);
  for (size_t i = 0; i < keys.size(); ++i) first_vertex[i + 1] = first_vertex[i] + blocks[i].positions.size();

  // Pass 2, per block: edge references -> global vertex indices (the owner always has the vertex:
  // it saw the same two observed voxels of opposite sign).
  std::vector<std::vector<Eigen::Vector3i>> triangles(keys.size());
  tbb::parallel_for(tbb::blocked_range<size_t>(0, keys.size(), 16), [&](const tbb::blocked_range<size_t>& r) {
    for (size_t i = r.begin(); i != r.end(); ++i) {
      const BlockMesh& b = blocks[i];
      for (size_t t = 0; t + 2 < b.refs.size(); t += 3) {
        Eigen::Vector3i tri;
        bool ok = true;
        for (int k = 0; k < 3 && ok; ++k) {
          const int owner = b.owners[b.refs[t + k] >> 24];
          const int32_t id = static_cast<int32_t>(b.refs[t + k] & 0xFFFFFFu);
          ok = owner >= 0;
          if (!ok) break;
          const auto& ids = blocks[owner].edge_ids;
          const auto it = std::lower_bound(ids.begin(), ids.end(), id);
          ok = it != ids.end() && *it == id;
          if (ok) tri[k] = static_cast<int>(first_vertex[owner] + (it - ids.begin()));
        }
        if (ok) triangles[i].push_back(tri);
      }
    }
  });

  Mesh mesh;
  mesh.vertices.reserve(first_vertex.back());
  mesh.normals.reserve(first_vertex.back());
  for (size_t i = 0; i < keys.size(); ++i) {
    const BlockMesh& b = blocks[i];
    mesh.vertices.insert(mesh.vertices.end(), b.positions.begin(), b.positions.end());
    mesh.normals.insert(mesh.normals.end(), b.normals.begin(), b.normals.end());
    mesh.colours.insert(mesh.colours.end(), b.colours.begin(), b.colours.end());
    mesh.triangles.insert(mesh.triangles.end(), triangles[i].begin(), triangles[i].end());
  }
  RemoveUnreferencedVertices(&mesh);
  return mesh;
}

}  // namespace recon
