// IMU files: CSV "t,gx,gy,gz,ax,ay,az" (s, rad/s, m/s^2) or TUM accelerometer.txt "t ax ay az".
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "pipeline/core/hash.h"
#include "stages/decode/session.h"

namespace recon {

struct ImuData {
  std::vector<ImuSample> samples;  // sorted by time, offset applied
  bool has_gyro = false;
  Digest content_digest;           // of the file's bytes
};

// Reads an IMU file; the column count decides the kind (7: gyro + accel, 4: accel only). A first line
// of column names is allowed. Throws InputError naming file:line for malformed, unsorted or
// duplicated samples. Timestamps are multiplied by `time_scale` into seconds (1e-9 for EuRoC's ns).
ImuData ReadImuFile(const std::filesystem::path& path, double time_offset, double time_scale = 1);

}  // namespace recon
