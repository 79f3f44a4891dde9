// ExtractOrb on real frames of the repository's sample_data (the checks of orb_frame_checks.cc; the
// fr3/teddy instance is orb_features_teddy_test.cc, label shared) and on degenerate images; the
// features blob round trip of an empty frame; the options.
#include <gtest/gtest.h>
#include <opencv2/core.hpp>

#include <string>

#include "stages/features/orb_features.h"
#include "tests/features/orb_frame_checks.h"

namespace recon {
namespace test {

// fr1/desk row 0, undistorted: 1000 keypoints (the budget), 26 of the 48 grid cells with FAST corners,
// 939 with depth (measured) - teddy's thresholds (800 keypoints, half the cells, half with depth) hold
// unchanged. The cabinet keyframes are not used: with 90-170 keypoints in 4-9 textured cells the
// budget is not shared out, and the spread check's 3x-quota bound has no meaning there.
INSTANTIATE_TEST_SUITE_P(Sample, OrbFrameTest, ::testing::Values(OrbFrameCase{DeskFrame(0), 800, 24, 0.5}),
                         OrbFrameName);

}  // namespace test

namespace {

TEST(OrbTest, BlackImageGivesNoFeatures) {
  const cv::Mat black(480, 640, CV_8UC3, cv::Scalar::all(0));
  const cv::Mat depth(480, 640, CV_32FC1, cv::Scalar(1.0f));
  const FrameFeatures f = ExtractOrb(black, depth, test::TumFr3(), OrbOptions());
  EXPECT_EQ(f.size(), 0u);
  EXPECT_EQ(f.descriptors.rows, 0);
  FrameFeatures back;
  std::string error;
  ASSERT_TRUE(DecodeFeatures(EncodeFeatures(f), &back, &error)) << error;
  EXPECT_TRUE(test::SameFeatures(f, back));
  EXPECT_EQ(ExtractOrb(cv::Mat(), cv::Mat(), test::TumFr3(), OrbOptions()).size(), 0u);
}

// Images too small for a pyramid level (OpenCV's ORB asserts on those) give no features, not a crash.
TEST(OrbTest, TinyImagesDoNotCrash) {
  for (int side : {1, 5, 20, 38, 40, 64}) {
    cv::Mat noise(side, side + 3, CV_8UC3);
    cv::randu(noise, 0, 255);
    const FrameFeatures f = ExtractOrb(noise, cv::Mat(), test::TumFr3(), OrbOptions());
    EXPECT_EQ(f.descriptors.rows, static_cast<int>(f.size())) << side;
    if (side < 2 * OrbOptions().edge_threshold + 1) {
      EXPECT_EQ(f.size(), 0u) << side;
    }
  }
}

TEST(OrbTest, OptionsAreChecked) {
  OrbOptions o;
  EXPECT_NO_THROW(o.Check());
  o.scale_factor = 1.0;
  EXPECT_THROW(o.Check(), OptionError);
  o = OrbOptions();
  o.max_depth = o.min_depth;
  try {
    o.Check();
    ADD_FAILURE() << "max_depth == min_depth accepted";
  } catch (const OptionError& e) {
    EXPECT_EQ(e.key(), "max_depth");
  }
  EXPECT_EQ(FieldNames([&](OptionVisitor& v) { o.Describe(v); }).size(), 9u);
}

}  // namespace
}  // namespace recon
