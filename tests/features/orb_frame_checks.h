// ExtractOrb's checks on one real RGB-D frame (count, spread, depth flags, back-projection,
// determinism, grey input, the blob), as a parameterised suite: orb_features_test.cc instantiates it
// on sample_data frames, orb_features_teddy_test.cc (label shared) on fr3/teddy. What depends on the
// frame's content is a parameter, derived per frame.
#pragma once

#include <gtest/gtest.h>

#include <cstddef>
#include <ostream>

#include "stages/features/orb_features.h"
#include "tests/features/features_test_frames.h"

namespace recon::test {

struct OrbFrameCase {
  FrameSource frame;
  size_t min_features = 0;     // ExtractOrb keeps at least this many (of OrbOptions::max_features)
  int min_textured_cells = 0;  // grid cells with >= 3 FAST corners: the spread check must cover this many
  double min_with_depth = 0;   // fraction of the features with valid depth
};
inline void PrintTo(const OrbFrameCase& c, std::ostream* os) { *os << c.frame.name; }
inline std::string OrbFrameName(const ::testing::TestParamInfo<OrbFrameCase>& info) { return info.param.frame.name; }

// Same keypoints, points, flags and descriptors, bit for bit.
bool SameFeatures(const FrameFeatures& x, const FrameFeatures& y);

class OrbFrameTest : public ::testing::TestWithParam<OrbFrameCase> {
 protected:
  void SetUp() override;
  RgbdFrame frame_;
  Intrinsics K_;
  OrbOptions options_;
  FrameFeatures features_;
};

}  // namespace recon::test
