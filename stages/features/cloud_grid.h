// Integer grid cells for the voxel grid and the neighbour search of the cloud steps; their packing
// and the hash from a packed cell to an int are pipeline/core/cell_table.h's. Internal to
// stage_cloud_core.
#pragma once

#include <cmath>
#include <cstdint>

#include "pipeline/core/cell_table.h"

namespace recon::cloud {

// The cell of coordinate c for cells of side 1 / inv_side: floor(c * inv_side), as pcl::VoxelGrid.
inline int64_t CellOf(float c, float inv_side) {
  const float f = std::floor(c * inv_side);
  // Beyond the range the value only has to be out of range, and not overflow the conversion.
  return f > static_cast<float>(kCellRange) ? kCellRange : f < -static_cast<float>(kCellRange) ? -kCellRange
                                                                                               : static_cast<int64_t>(f);
}

}  // namespace recon::cloud
