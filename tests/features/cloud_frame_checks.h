// The keyframe cloud's checks on one real RGB-D frame (geometry and descriptor invariants, the steps
// against the PCL classes they reproduce, the PCL backend, on-demand FPFH, determinism, the cache
// blob), as a parameterised suite: cloud_features_test.cc instantiates it on sample_data frames,
// cloud_features_teddy_test.cc (label shared) on fr3/teddy. What depends on the frame's content is a
// parameter, derived per frame.
#pragma once

#include <gtest/gtest.h>

#include <cstddef>
#include <ostream>
#include <string>

#include "stages/features/cloud_features.h"
#include "tests/features/features_test_frames.h"

namespace recon::test {

struct CloudFrameCase {
  FrameSource frame;
  size_t min_points = 0, max_points = 0;  // bounds on the cloud's size with the default options (2 cm, 0.1-1.8 m)
};
inline void PrintTo(const CloudFrameCase& c, std::ostream* os) { *os << c.frame.name; }
inline std::string CloudFrameName(const ::testing::TestParamInfo<CloudFrameCase>& info) {
  return info.param.frame.name;
}

// Options that compute FPFH in the cloud (cloud.fpfh "always"), for the tests that read them.
CloudOptions WithFpfh();

class CloudFrameTest : public ::testing::TestWithParam<CloudFrameCase> {
 protected:
  void SetUp() override;
  // The frame's cloud WithFpfh(), computed once per frame for the tests that only read it.
  const CloudFeatures& Cloud() const;
  CloudFeatures Compute(const CloudOptions& options) const;

  RgbdFrame frame_;
  Intrinsics K_;
};

}  // namespace recon::test
