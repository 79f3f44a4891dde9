// Issue 19, part 4, on fr3/teddy (../shared): 25 candidates pairing teddy's keyframes with frames of
// fr3/cabinet and fr1/desk, and 25 aliased pairs of teddy's own frames (tests/e2e/injected_loops.h):
// none may be accepted, and the optimised ATE stays within 5 % of the run without them.
#include <gtest/gtest.h>

#include "tests/e2e/injected_loops.h"

namespace recon::test {
namespace {

TEST(InjectedLoopsSharedTest, TeddyRejectsFiftyWrongLoopsWithRealAppearance) {
  InjectionSpec spec;
  spec.foreign_sessions = {SampleDataDir() / "rgbd_dataset_freiburg3_cabinet_keyframes",
                           SharedDataDir() / "rgbd_dataset_freiburg1_desk_9frames"};
  CheckInjectedLoopsAreRejected(SharedDataDir() / "rgbd_dataset_freiburg3_teddy_200frames", spec);
}

}  // namespace
}  // namespace recon::test
