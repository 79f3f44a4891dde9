// 3D registration on real TUM data, fr3/cabinet (issue: 3D registration, "must show"); the fr3/teddy
// figures are in shared_data_test.cc.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>

#include "tests/e2e/e2e_support.h"
#include "tests/e2e/tum_modes.h"

namespace recon::test {
namespace {

std::filesystem::path Cabinet() { return SourceDir() / "sample_data" / "rgbd_dataset_freiburg3_cabinet_keyframes"; }

TEST(Registration3dTest, CabinetConsecutivePairsWithinFiveCentimetresAndThreeDegrees) {
  TempDir work;
  std::map<std::string, double> rate;
  for (const std::string mode : {"3d", "2d", "combined"}) {
    const auto run = RunMode(Cabinet(), work.path(), mode, {"registration.mode=" + mode});
    ASSERT_TRUE(run.contains("metrics")) << mode;
    rate[mode] = run["metrics"]["pairs"]["selected"]["within_rate"].get<double>();
    RecordProperty("within_rate_" + mode, std::to_string(rate[mode]));
    std::printf("cabinet %-8s: %.1f%% of consecutive pairs within 5 cm / 3 deg, odometry ATE %.4f m\n", mode.c_str(),
                100 * rate[mode], OdometryAte(run));
  }
  EXPECT_GE(rate["3d"], 0.90);
  EXPECT_GE(rate["combined"], 0.90);
}

}  // namespace
}  // namespace recon::test
