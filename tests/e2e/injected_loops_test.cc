// Issue 19, part 4: 50 wrong loop candidates with real appearance injected into fr3/cabinet (25 with
// the frames of fr1/desk, 25 aliased pairs of cabinet's own frames; tests/e2e/injected_loops.h): none
// may be accepted, and the optimised ATE stays within 5 % of the run without them.
#include "tests/e2e/injected_loops.h"

#include <gtest/gtest.h>

namespace recon::test {
namespace {

TEST(InjectedLoopsTest, CabinetRejectsFiftyWrongLoopsWithRealAppearance) {
  InjectionSpec spec;
  spec.foreign_sessions = {SampleDataDir() / "rgbd_dataset_freiburg1_desk_9frames"};
  CheckInjectedLoopsAreRejected(SampleDataDir() / "rgbd_dataset_freiburg3_cabinet_keyframes", spec);
}

}  // namespace
}  // namespace recon::test
