#include "stages/export/occupancy_grid.h"

#include <fmt/format.h>

#include <algorithm>
#include <climits>
#include <stdexcept>
#include <cmath>
#include <vector>

#include "pipeline/core/image_io.h"
#include "stages/export/gltf_writer.h"

namespace recon {

void OccupancyGridOptions::Describe(OptionVisitor& v) {
  v.Field("up_axis", &up_axis, OneOf({"z", "-y", "y"}).Doc("up axis of the world frame; becomes the map's +z"));
  v.Field("z_min", &z_min, Any().Doc("height slice of the grid, lower end, map frame, m"));
  v.Field("z_max", &z_max, Any().Doc("height slice of the grid, upper end, map frame, m"));
}

void OccupancyGridOptions::Check() const {
  CheckSpecs(*this);
  MapFromWorld(up_axis);
  if (!(z_max > z_min)) throw OptionError("z_max", "must be above z_min (m)");
}

Eigen::Matrix3d MapFromWorld(std::string_view up_axis) {
  Eigen::Matrix3d map_from_gltf;
  map_from_gltf << 1, 0, 0, 0, 0, -1, 0, 1, 0;  // glTF (x, y up, z front) -> ROS (x, y, z up)
  return map_from_gltf * GltfFromWorld(up_axis);
}

namespace {

// A leaf in map-frame cell units: cells [x, x + n) x [y, y + n) x [z, z + n).
struct CellBox {
  long x, y, z, n;
  bool occupied;
};

}  // namespace

OccupancyGrid MakeOccupancyGrid(const OctoMapBuilder& map, const OccupancyGridOptions& options) {
  options.Check();
  const Eigen::Matrix3d map_from_world = MapFromWorld(options.up_axis);
  const double res = map.options().resolution;
  // Finest-level layers whose centre height lies in [z_min, z_max].
  const long layer_lo = static_cast<long>(std::ceil(options.z_min / res - 0.5));
  const long layer_hi = static_cast<long>(std::floor(options.z_max / res - 0.5));

  long x_lo = LONG_MAX, x_hi = LONG_MIN, y_lo = LONG_MAX, y_hi = LONG_MIN;  // [lo, hi) over all known leaves
  std::vector<CellBox> slice;
  map.ForEachLeaf([&](const OctoLeaf& leaf) {
    const Eigen::Vector3d corner = map_from_world * leaf.centre - Eigen::Vector3d::Constant(leaf.size / 2);
    CellBox b;
    b.n = std::lround(leaf.size / res);
    b.x = std::lround(corner.x() / res);
    b.y = std::lround(corner.y() / res);
    b.z = std::lround(corner.z() / res);
    b.occupied = leaf.occupied;
    x_lo = std::min(x_lo, b.x);
    x_hi = std::max(x_hi, b.x + b.n);
    y_lo = std::min(y_lo, b.y);
    y_hi = std::max(y_hi, b.y + b.n);
    if (b.z <= layer_hi && b.z + b.n - 1 >= layer_lo) slice.push_back(b);
  });

  OccupancyGrid grid;
  grid.resolution = res;
  if (x_lo == LONG_MAX) {
    grid.cells = cv::Mat(1, 1, CV_8SC1, cv::Scalar(kCellUnknown));
    return grid;
  }
  grid.origin = res * Eigen::Vector2d(static_cast<double>(x_lo), static_cast<double>(y_lo));
  const int cols = static_cast<int>(x_hi - x_lo), rows = static_cast<int>(y_hi - y_lo);
  grid.cells = cv::Mat(rows, cols, CV_8SC1, cv::Scalar(kCellUnknown));
  // Occupied wins over free whatever the order: free never overwrites occupied.
  for (const CellBox& b : slice) {
    const int8_t value = b.occupied ? kCellOccupied : kCellFree;
    for (long y = b.y; y < b.y + b.n; ++y) {
      int8_t* row = grid.cells.ptr<int8_t>(rows - 1 - static_cast<int>(y - y_lo));
      for (long x = b.x; x < b.x + b.n; ++x) {
        int8_t& cell = row[x - x_lo];
        if (cell != kCellOccupied) cell = value;
      }
    }
  }
  return grid;
}

std::string EncodeOccupancyPng(const OccupancyGrid& grid) {
  if (grid.cells.empty() || grid.cells.type() != CV_8SC1)
    throw std::invalid_argument("EncodeOccupancyPng: the grid must be a non-empty CV_8SC1 image");
  cv::Mat grey(grid.cells.size(), CV_8UC1);
  for (int r = 0; r < grey.rows; ++r) {
    const int8_t* in = grid.cells.ptr<int8_t>(r);
    uint8_t* out = grey.ptr<uint8_t>(r);
    for (int c = 0; c < grey.cols; ++c)
      out[c] = in[c] == kCellOccupied ? 0 : in[c] == kCellFree ? 254 : 205;  // map_saver's values
  }
  return EncodePng(grey, 9);
}

std::string OccupancyYaml(const std::string& image_file, double resolution, const Eigen::Vector3d& origin,
                          int negate, double occupied_thresh, double free_thresh) {
  // The file name is a double-quoted YAML scalar, so any name parses.
  std::string quoted;
  for (char c : image_file) {
    if (c == '"' || c == '\\') quoted.push_back('\\');
    quoted.push_back(c);
  }
  // fmt's "{}" is the shortest text that reads back as the same double: stable and exact.
  return fmt::format(
      "image: \"{}\"\nmode: trinary\nresolution: {}\norigin: [{}, {}, {}]\nnegate: {}\noccupied_thresh: {}\n"
      "free_thresh: {}\n",
      quoted, resolution, origin.x(), origin.y(), origin.z(), negate, occupied_thresh, free_thresh);
}

}  // namespace recon
