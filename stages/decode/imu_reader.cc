#include "stages/decode/imu_reader.h"

#include <fmt/format.h>

#include "pipeline/core/error.h"
#include "pipeline/core/fs.h"
#include "pipeline/core/text.h"

namespace recon {

ImuData ReadImuFile(const std::filesystem::path& path, double time_offset, double time_scale) {
  const std::string text = ReadInputFile(path);
  const std::string name = path.string();
  ImuData out;
  out.content_digest = HashString(text);
  size_t columns = 0;
  bool first = true;
  int last_line = 0;
  ForEachDataLine(text, [&](int line, const std::vector<std::string_view>& f) {
    double probe;
    if (first && !ParseDouble(f[0], &probe)) {  // a header of column names
      first = false;
      return;
    }
    first = false;
    if (columns == 0) {
      if (f.size() != 7 && f.size() != 4)
        throw InputError(fmt::format("{}:{}: expected 7 values 't,gx,gy,gz,ax,ay,az' or 4 values 't ax ay az', found {}",
                                     name, line, f.size()));
      columns = f.size();
      out.has_gyro = columns == 7;
    } else if (f.size() != columns) {
      throw InputError(fmt::format("{}:{}: expected {} values like the lines before, found {}", name, line, columns,
                                   f.size()));
    }
    double v[7] = {0, 0, 0, 0, 0, 0, 0};
    for (size_t k = 0; k < columns; ++k) v[k] = ParseDoubleField(f[k], name, line);
    ImuSample s;
    s.t = v[0] * time_scale + time_offset;
    if (columns == 7) {
      s.gyro = Eigen::Vector3d(v[1], v[2], v[3]);
      s.accel = Eigen::Vector3d(v[4], v[5], v[6]);
    } else {
      s.accel = Eigen::Vector3d(v[1], v[2], v[3]);
    }
    if (!out.samples.empty() && s.t <= out.samples.back().t)
      throw InputError(fmt::format("{}:{}: timestamp {:.6f} is not after line {}'s; IMU samples must be sorted and "
                                   "unique",
                                   name, line, v[0] * time_scale, last_line));
    out.samples.push_back(s);
    last_line = line;
  });
  if (out.samples.empty()) throw InputError(name + ": no IMU samples");
  return out;
}

}  // namespace recon
