// The keyframe cloud's frame checks (cloud_frame_checks.cc) on TUM fr3/teddy, ../shared (label shared).
#include "tests/features/cloud_frame_checks.h"

namespace recon::test {

// Frames 20 and 40 of associations.txt: within cloud.max_depth (1.8 m) they hold the bear and its
// box, ~1,400 and ~1,600 points at 2 cm.
INSTANTIATE_TEST_SUITE_P(Teddy, CloudFrameTest,
                         ::testing::Values(CloudFrameCase{TeddyFrame(20), 1000, 20000},
                                           CloudFrameCase{TeddyFrame(40), 1000, 20000}),
                         CloudFrameName);

}  // namespace recon::test
