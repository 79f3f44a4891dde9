// Matching on real TUM fr3/teddy pairs of ../shared (label shared), checked against the ground-truth
// poses (the claim: the predicted window keeps the true matches and drops the false ones).
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "pipeline/core/trajectory_io.h"
#include "stages/decode/sensor_presets.h"
#include "tests/registration/matching_support.h"
#include "tests/support/test_support.h"

namespace recon {
namespace {

// TUM fr3 (the teddy images are already undistorted).
Intrinsics TeddyIntrinsics() { return FindSensorPreset("tum_fr3")->intrinsics; }

// Nine consecutive pairs spread over the sequence (rows 10-11, 30-31, ..., 170-171 of
// associations.txt), predicted with the raw ground truth and judged against the corrected one.
TEST(MatchTeddyTest, WindowKeepsBruteForceInliersAndDropsFalseMatches) {
  const auto dir = test::SharedDataDir() / "rgbd_dataset_freiburg3_teddy_200frames";
  const std::vector<test::TumPair> pairs = test::ReadAssociations(dir);
  ASSERT_GE(pairs.size(), 172u);
  const std::vector<StampedPose> gt = ReadTumTrajectory(dir / "groundtruth.txt");
  test::MatchTally tally;
  for (int first = 10; first <= 170; first += 20) {
    const test::PosedFeatures a = test::LoadPosedFeatures(dir, pairs[first], TeddyIntrinsics(), gt);
    const test::PosedFeatures b = test::LoadPosedFeatures(dir, pairs[first + 1], TeddyIntrinsics(), gt);
    test::CheckWindowOnPair(a, b, TeddyIntrinsics(), std::to_string(first), test::PairLimits(), &tally);
  }
  test::PrintTally("teddy", tally);
  EXPECT_LE(tally.window_false, 0.01 * tally.window_judged);
}

}  // namespace
}  // namespace recon
