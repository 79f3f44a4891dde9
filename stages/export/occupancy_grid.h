// A 2D occupancy grid from the OctoMap, in the ROS map_server format (an 8-bit grey PNG and a YAML
// file), for navigation stacks and floor plans.
//
// Map frame. ROS maps are z-up (REP 103) with the image in the x-y plane. The map frame is our world
// rotated so that its up axis (the same `up_axis` as the glTF writer's) becomes +z:
// map_from_world = (glTF +Y up -> z up: (x, y, z) -> (x, -z, y)) * GltfFromWorld(up_axis), i.e.
//   "z"  : (x, y, z) -> (x,  y,  z)
//   "-y" : (x, y, z) -> (x,  z, -y)
//   "y"  : (x, y, z) -> (x, -z,  y)
// Each is an axis permutation with signs, so voxels stay aligned with the grid's cells.
//
// Cells have the octree's resolution and its voxel boundaries (multiples of the resolution). A cell
// is occupied when some occupied voxel of its column lies in the height slice, free when none does
// but some free one does, unknown otherwise; a voxel lies in the slice when the height of its centre
// (of some finest-level voxel it holds, for pruned leaves) is in [z_min, z_max]. The grid covers the
// map-frame x-y bounds of all known voxels (not only those in the slice), row 0 at the largest y as
// map_server expects; `origin` is the lower-left corner of the bottom-left cell.
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include <string>
#include <string_view>

#include "pipeline/config/options.h"
#include "stages/export/octomap_writer.h"

namespace recon {

// Options of the 2D occupancy grid.
struct OccupancyGridOptions {
  std::string up_axis = "-y";  // our world's up axis: "z", "-y" or "y" (as GltfOptions::up_axis)
  double z_min = -1.0;         // height slice, map frame (world up), m, relative to the first camera ...
  double z_max = 0.3;          // ... (held ~1.2-1.5 m above the floor): above the floor, below the ceiling

  void Describe(OptionVisitor& v);
  // Throws OptionError(field, message): unknown up_axis, z_min >= z_max.
  void Check() const;
};

// The rotation map_from_world for an up axis (see above); throws OptionError("up_axis") otherwise.
Eigen::Matrix3d MapFromWorld(std::string_view up_axis);

// Cell values, those of ROS nav_msgs/OccupancyGrid.
constexpr int8_t kCellUnknown = -1;
constexpr int8_t kCellFree = 0;
constexpr int8_t kCellOccupied = 100;

// A 2D occupancy grid in the map frame.
struct OccupancyGrid {
  double resolution = 0.05;                       // m per cell
  Eigen::Vector2d origin = Eigen::Vector2d::Zero();  // map-frame x, y of the bottom-left cell's outer corner, m
  cv::Mat cells;                                  // CV_8SC1, kCell*; row 0 = largest y, column 0 = smallest x

  int width() const { return cells.cols; }
  int height() const { return cells.rows; }
  // Map-frame x, y of the centre of cell (row, col).
  Eigen::Vector2d CellCentre(int row, int col) const {
    return origin + resolution * Eigen::Vector2d(col + 0.5, height() - row - 0.5);
  }
};

// The grid of the builder's map. A map without known voxels gives one unknown cell at the origin.
// Throws OptionError for invalid options.
OccupancyGrid MakeOccupancyGrid(const OctoMapBuilder& map, const OccupancyGridOptions& options);

// The grid as map_server's 8-bit grey PNG: 0 occupied, 254 free, 205 unknown (what map_saver writes;
// with negate 0 and the thresholds below map_server reads the same three states back).
std::string EncodeOccupancyPng(const OccupancyGrid& grid);

// The map_server YAML describing `image_file`: resolution (m/cell), origin (x, y, yaw in rad) and the
// trinary-mode thresholds.
std::string OccupancyYaml(const std::string& image_file, double resolution, const Eigen::Vector3d& origin,
                          int negate = 0, double occupied_thresh = 0.65, double free_thresh = 0.196);

}  // namespace recon
