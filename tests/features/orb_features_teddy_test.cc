// ExtractOrb's frame checks (orb_frame_checks.cc) on TUM fr3/teddy, ../shared (label shared).
#include "tests/features/orb_frame_checks.h"

namespace recon::test {

// Frame 20 of associations.txt (the bear on its box, well textured): at least 800 of the 1000
// keypoints, half of the 48 grid cells with FAST corners, more than half the features with depth.
INSTANTIATE_TEST_SUITE_P(Teddy, OrbFrameTest, ::testing::Values(OrbFrameCase{TeddyFrame(20), 800, 24, 0.5}),
                         OrbFrameName);

}  // namespace recon::test
