// Ground truth and every other TUM trajectory ("timestamp tx ty tz qx qy qz qw"), through
// ParseTumTrajectory (ReadSession and `recon eval` read the file's text and pass it here).
#include <cmath>

#include "pipeline/core/error.h"
#include "pipeline/core/trajectory_io.h"
#include "tests/fuzz/fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace recon;
  const std::string text(fuzz::AsText(data, size));
  fuzz::ExpectReturnOrError("groundtruth", [&] {
    const std::vector<StampedPose> poses = ParseTumTrajectory(text, "groundtruth.txt");
    for (const StampedPose& p : poses) {
      const Eigen::Matrix3d r = p.world_from_cam.linear();
      fuzz::Require(std::isfinite(p.t) && p.world_from_cam.matrix().allFinite() &&
                        (r * r.transpose() - Eigen::Matrix3d::Identity()).norm() < 1e-6,
                    "groundtruth", "a pose that is not finite or whose rotation is not a rotation");
    }
  });
  return 0;
}
