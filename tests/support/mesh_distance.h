// Distances between meshes and true surfaces, for the export tests (header-only): point-to-triangle
// distance, nearest-triangle queries through a hash grid, mean / 95th-percentile summaries, and a
// reader for the binary PLY meshes recon writes (stages/export/ply_writer.h describes the layout).
#pragma once

#include <Eigen/Core>

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <sstream>
#include <stdexcept>
#include <string>
#include <unordered_map>
#include <vector>

#include "stages/export/mesh.h"

namespace recon::test {

struct DistanceStats {
  double mean = 0, p95 = 0;
};

inline DistanceStats Summarise(std::vector<double> d) {
  DistanceStats s;
  if (d.empty()) return s;
  for (double x : d) s.mean += x / static_cast<double>(d.size());
  std::nth_element(d.begin(), d.begin() + static_cast<long>(d.size() * 95 / 100), d.end());
  s.p95 = d[d.size() * 95 / 100];
  return s;
}

// Distance from p to triangle abc (the closest-point regions of Ericson, Real-Time Collision
// Detection, 5.1.5).
inline double PointTriangleDistance(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                                    const Eigen::Vector3d& c) {
  const Eigen::Vector3d ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return ap.norm();
  const Eigen::Vector3d bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return bp.norm();
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) return (p - (a + ab * (d1 / (d1 - d3)))).norm();
  const Eigen::Vector3d cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return cp.norm();
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) return (p - (a + ac * (d2 / (d2 - d6)))).norm();
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && d4 - d3 >= 0 && d5 - d6 >= 0) return (p - (b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6))))).norm();
  const double denom = 1 / (va + vb + vc);
  return (p - (a + ab * (vb * denom) + ac * (vc * denom))).norm();
}

// Nearest-triangle queries through a hash grid of triangle centroids (cells of 2 cm, 5^3 searched:
// exact up to ~2.8 cm, an upper bound beyond, capped at 10 cm).
class TriangleGrid {
 public:
  explicit TriangleGrid(const Mesh& mesh) : mesh_(mesh) {
    for (size_t i = 0; i < mesh.triangles.size(); ++i) {
      const Eigen::Vector3i& t = mesh.triangles[i];
      cells_[Cell((mesh.vertices[t[0]] + mesh.vertices[t[1]] + mesh.vertices[t[2]]).cast<double>() / 3)].push_back(i);
    }
  }
  double Distance(const Eigen::Vector3d& p) const {
    double best = 0.1;
    const Eigen::Vector3i c = (p / kCell).array().floor().cast<int>();
    for (int dz = -2; dz <= 2; ++dz)
      for (int dy = -2; dy <= 2; ++dy)
        for (int dx = -2; dx <= 2; ++dx) {
          const auto it = cells_.find(Key(c + Eigen::Vector3i(dx, dy, dz)));
          if (it == cells_.end()) continue;
          for (size_t i : it->second) {
            const Eigen::Vector3i& t = mesh_.triangles[i];
            best = std::min(best, PointTriangleDistance(p, mesh_.vertices[t[0]].cast<double>(),
                                                        mesh_.vertices[t[1]].cast<double>(),
                                                        mesh_.vertices[t[2]].cast<double>()));
          }
        }
    return best;
  }

 private:
  static constexpr double kCell = 0.02;
  static int64_t Key(const Eigen::Vector3i& c) {
    return ((int64_t{c.x()} + 4096) << 26) | ((int64_t{c.y()} + 4096) << 13) | (int64_t{c.z()} + 4096);
  }
  static int64_t Cell(const Eigen::Vector3d& p) { return Key((p / kCell).array().floor().cast<int>()); }

  const Mesh& mesh_;
  std::unordered_map<int64_t, std::vector<size_t>> cells_;
};

// A mesh from a binary PLY written by EncodeMeshPly (float x y z [nx ny nz] [uchar red green blue],
// faces as uchar-counted int lists). Throws std::runtime_error on anything else.
inline Mesh ReadMeshPly(const std::string& bytes) {
  const size_t end = bytes.find("end_header\n");
  if (end == std::string::npos) throw std::runtime_error("PLY: no end_header");
  std::istringstream head(bytes.substr(0, end));
  size_t n_vertices = 0, n_faces = 0;
  std::vector<std::string> props;
  std::string element;
  for (std::string line; std::getline(head, line);) {
    std::istringstream words(line);
    std::string w, type, name;
    words >> w;
    if (w == "format" && line != "format binary_little_endian 1.0") throw std::runtime_error("PLY: " + line);
    if (w == "element") {
      size_t count = 0;
      words >> element >> count;
      (element == "vertex" ? n_vertices : n_faces) = count;
    } else if (w == "property" && element == "vertex") {
      words >> type >> name;
      props.push_back(name);
    }
  }
  const bool normals = std::find(props.begin(), props.end(), "nx") != props.end();
  const bool colours = std::find(props.begin(), props.end(), "red") != props.end();
  const size_t stride = 12 + (normals ? 12 : 0) + (colours ? 3 : 0);
  const size_t need = end + 11 + n_vertices * stride + n_faces * 13;
  if (bytes.size() != need) throw std::runtime_error("PLY: body of the wrong size");
  Mesh m;
  const char* p = bytes.data() + end + 11;
  for (size_t i = 0; i < n_vertices; ++i, p += stride) {
    Eigen::Vector3f v;
    std::memcpy(v.data(), p, 12);
    m.vertices.push_back(v);
    if (normals) {
      std::memcpy(v.data(), p + 12, 12);
      m.normals.push_back(v);
    }
    if (colours) {
      const char* c = p + (normals ? 24 : 12);
      m.colours.emplace_back(static_cast<uint8_t>(c[0]), static_cast<uint8_t>(c[1]), static_cast<uint8_t>(c[2]));
    }
  }
  for (size_t i = 0; i < n_faces; ++i, p += 13) {
    if (static_cast<uint8_t>(*p) != 3) throw std::runtime_error("PLY: a face that is not a triangle");
    Eigen::Vector3i t;
    std::memcpy(t.data(), p + 1, 12);
    m.triangles.push_back(t);
  }
  return m;
}

}  // namespace recon::test
