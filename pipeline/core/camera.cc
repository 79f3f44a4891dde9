#include "pipeline/core/camera.h"

#include <fmt/format.h>

namespace recon {

std::string Intrinsics::ToString() const {
  return fmt::format("{}x{} fx={} fy={} cx={} cy={} d=[{} {} {} {} {}]", width, height, fx, fy, cx, cy, dist[0],
                     dist[1], dist[2], dist[3], dist[4]);
}

std::string Intrinsics::KeyText() const {
  return fmt::format("{}x{};{:.17g};{:.17g};{:.17g};{:.17g};{:.17g};{:.17g};{:.17g};{:.17g};{:.17g}", width, height, fx,
                     fy, cx, cy, dist[0], dist[1], dist[2], dist[3], dist[4]);
}

}  // namespace recon
