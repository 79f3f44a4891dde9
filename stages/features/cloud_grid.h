// Integer grid cells for the voxel grid and the neighbour search of the cloud steps, and a small
// open-addressing hash from a packed cell to an int (pipeline/core/cell_table.h). Internal to
// stage_cloud_core.
#pragma once

#include <cmath>
#include <cstdint>
#include <vector>

#include "pipeline/core/cell_table.h"

namespace recon::cloud {

constexpr int64_t kCellRange = int64_t{1} << 20;  // cells per axis either side of the origin

// The cell of coordinate c for cells of side 1 / inv_side: floor(c * inv_side), as pcl::VoxelGrid.
inline int64_t CellOf(float c, float inv_side) {
  const float f = std::floor(c * inv_side);
  // Beyond the range the value only has to be out of range, and not overflow the conversion.
  return f > static_cast<float>(kCellRange) ? kCellRange : f < -static_cast<float>(kCellRange) ? -kCellRange
                                                                                               : static_cast<int64_t>(f);
}

inline bool InCellRange(int64_t c) { return c > -kCellRange && c < kCellRange; }

// 21 bits per axis. Out-of-range cells wrap; that is harmless where cells only select candidates
// that are then tested by distance, and callers that need unique cells check InCellRange.
inline uint64_t PackCell(int64_t x, int64_t y, int64_t z) {
  constexpr uint64_t kMask = (uint64_t{1} << 21) - 1;
  const auto bits = [](int64_t c) { return static_cast<uint64_t>(c + kCellRange) & kMask; };
  return (bits(x) << 42) | (bits(y) << 21) | bits(z);
}

}  // namespace recon::cloud
