#include "stages/export/mesh_cleanup.h"

#include <numeric>
#include <vector>

namespace recon {
namespace {

// Union-find over vertex indices with path halving; the smaller index becomes the root, so the
// result depends only on the mesh.
class DisjointSets {
 public:
  explicit DisjointSets(size_t n) : parent_(n) { std::iota(parent_.begin(), parent_.end(), 0); }
  int Find(int i) {
    while (parent_[i] != i) i = parent_[i] = parent_[parent_[i]];
    return i;
  }
  void Union(int a, int b) {
    a = Find(a), b = Find(b);
    if (a < b) parent_[b] = a;
    if (b < a) parent_[a] = b;
  }

 private:
  std::vector<int> parent_;
};

DisjointSets Components(const Mesh& mesh) {
  DisjointSets sets(mesh.vertices.size());
  for (const Eigen::Vector3i& t : mesh.triangles) {
    sets.Union(t[0], t[1]);
    sets.Union(t[0], t[2]);
  }
  return sets;
}

}  // namespace

void RemoveUnreferencedVertices(Mesh* mesh) {
  std::vector<int> remap(mesh->vertices.size(), -1);
  for (const Eigen::Vector3i& t : mesh->triangles)
    for (int k = 0; k < 3; ++k) remap[t[k]] = 0;
  int kept = 0;
  for (size_t i = 0; i < remap.size(); ++i) {
    if (remap[i] < 0) continue;
    remap[i] = kept;
    mesh->vertices[kept] = mesh->vertices[i];
    if (!mesh->normals.empty()) mesh->normals[kept] = mesh->normals[i];
    if (!mesh->colours.empty()) mesh->colours[kept] = mesh->colours[i];
    ++kept;
  }
  mesh->vertices.resize(kept);
  if (!mesh->normals.empty()) mesh->normals.resize(kept);
  if (!mesh->colours.empty()) mesh->colours.resize(kept);
  for (Eigen::Vector3i& t : mesh->triangles)
    for (int k = 0; k < 3; ++k) t[k] = remap[t[k]];
}

void RemoveSmallComponents(Mesh* mesh, int min_triangles) {
  if (min_triangles <= 1 || mesh->triangles.empty()) return;
  DisjointSets sets = Components(*mesh);
  std::vector<int> count(mesh->vertices.size(), 0);
  for (const Eigen::Vector3i& t : mesh->triangles) ++count[sets.Find(t[0])];
  size_t kept = 0;
  for (const Eigen::Vector3i& t : mesh->triangles)
    if (count[sets.Find(t[0])] >= min_triangles) mesh->triangles[kept++] = t;
  mesh->triangles.resize(kept);
  RemoveUnreferencedVertices(mesh);
}

int CountComponents(const Mesh& mesh) {
  DisjointSets sets = Components(mesh);
  std::vector<char> root(mesh.vertices.size(), 0);
  int n = 0;
  for (const Eigen::Vector3i& t : mesh.triangles) {
    const int r = sets.Find(t[0]);
    n += !root[r];
    root[r] = 1;
  }
  return n;
}

}  // namespace recon
