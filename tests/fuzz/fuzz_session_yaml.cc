// session.yaml (format, camera, depth_scale, imu), through ParseSessionYaml.
#include <cmath>

#include "pipeline/core/error.h"
#include "stages/decode/session_yaml.h"
#include "tests/fuzz/fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace recon;
  const std::string text(fuzz::AsText(data, size));
  fuzz::ExpectReturnOrError("session_yaml", [&] {
    const SessionYaml y = ParseSessionYaml(text, "session.yaml");
    if (y.camera)
      fuzz::Require(y.camera->width > 0 && y.camera->height > 0 && y.camera->fx > 0 && y.camera->fy > 0, "session_yaml",
                    "accepted a camera whose size or focal length is not positive");
    fuzz::Require(y.depth_scale >= 0 && std::isfinite(y.imu_time_offset) && y.cam_from_imu.matrix().allFinite(),
                  "session_yaml", "accepted a negative depth scale or a non-finite IMU offset or extrinsic");
  });
  return 0;
}
