// Registration of depth from a camera of its own into the colour camera (RegisterDepth), against
// ray-cast ground truth: the synthetic room seen by a 512x424 depth camera 5 cm beside (and turned
// 2 degrees from) a 640x480 colour camera, noise-free, compared with the colour camera's own exact
// depth along a stretch of the synthetic loop.
#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

#include <cmath>

#include "pipeline/synth/render.h"
#include "pipeline/synth/session.h"
#include "pipeline/synth/scene.h"
#include "pipeline/synth/trajectory.h"
#include "stages/decode/frame_decoder.h"
#include "tests/support/test_support.h"

namespace recon {
namespace {

struct Agreement {
  double within_1cm = 0;  // of the pixels valid in both
  double coverage = 0;    // registered valid / truth valid
  size_t both = 0;
};

Agreement Compare(const cv::Mat& registered, const cv::Mat& truth) {
  size_t both = 0, close = 0, truth_valid = 0, registered_valid = 0;
  for (int y = 0; y < truth.rows; ++y)
    for (int x = 0; x < truth.cols; ++x) {
      const float t = truth.at<float>(y, x), r = registered.at<float>(y, x);
      truth_valid += t > 0;
      registered_valid += r > 0 && t > 0;
      if (t > 0 && r > 0) {
        ++both;
        close += std::abs(t - r) <= 0.01f;
      }
    }
  return {both ? static_cast<double>(close) / both : 0.0,
          truth_valid ? static_cast<double>(registered_valid) / truth_valid : 0.0, both};
}

class DepthRegistrationTest : public ::testing::Test {
 protected:
  void SetUp() override {
    options_.frames = 300;
    options_.depth_width = 512;
    options_.depth_height = 424;
    options_.depth_fx = options_.depth_fy = 365.0;
    options_.depth_cx = 255.5;
    options_.depth_cy = 211.5;
    options_.depth_baseline = 0.05;
    options_.depth_yaw_deg = 2.0;
    options_.Check();
  }
  synth::SynthOptions options_;
};

TEST_F(DepthRegistrationTest, MatchesTheColourCamerasTrueDepthWithin1cmOn99PercentOfPixels) {
  const synth::Scene scene = synth::Scene::Make(options_.seed);
  const synth::Trajectory trajectory(options_);
  const Intrinsics colour = options_.Camera(), depth_camera = options_.DepthCamera();
  const cv::Mat rays = PixelRays(depth_camera);
  for (const double t : {0.0, 2.5, 5.0, 7.5}) {
    const Eigen::Isometry3d world_from_colour = trajectory.WorldFromCam(t);
    cv::Mat bgr, truth, depth, unused;
    synth::RenderFrame(scene, colour, world_from_colour, &bgr, &truth);
    synth::RenderFrame(scene, depth_camera, world_from_colour * options_.ColourFromDepth(), &unused, &depth);
    const cv::Mat registered = RegisterDepth(depth, rays, depth_camera, options_.ColourFromDepth(), colour);
    const Agreement a = Compare(registered, truth);
    EXPECT_GT(a.both, 100000u) << "t=" << t;
    EXPECT_GE(a.within_1cm, 0.99) << "t=" << t;
    // Most of what the colour camera sees gets a depth (the rest is outside the depth camera's view
    // or hidden from it).
    EXPECT_GE(a.coverage, 0.85) << "t=" << t;
    std::cerr << "t=" << t << " s: within 1 cm " << a.within_1cm << ", coverage " << a.coverage << "\n";

    // Taken as registered (the depth image stretched over the colour image), the same depth is off.
    cv::Mat naive;
    cv::resize(depth, naive, truth.size(), 0, 0, cv::INTER_NEAREST);
    const Agreement b = Compare(naive, truth);
    EXPECT_LT(b.within_1cm, 0.9) << "t=" << t;
    std::cerr << "  treated as registered: within 1 cm " << b.within_1cm << "\n";
  }
}

// Through decode, with decode.colour_scale 0.5: the session on disk (16-bit depth PNGs of the depth
// camera), decoded into the half-size colour camera, against that camera's ray-cast depth.
TEST_F(DepthRegistrationTest, DecodeRegistersIntoTheScaledColourCamera) {
  test::TempDir dir("recon-depth-registration");
  options_.frames = 21;  // 2 s at 10 Hz, the shortest session the generator makes
  options_.fps = 10;
  options_.depth_noise = false;
  options_.salt_pepper = 0;
  synth::GenerateSession(options_, dir / "s", nullptr);
  DecodeOptions decode;
  decode.colour_scale = 0.5;
  const SessionInfo session = ReadSession(dir / "s", decode);
  ASSERT_TRUE(session.depth_intrinsics.has_value());
  EXPECT_EQ(session.depth_intrinsics->width, 512);
  const FrameDecoder decoder(session, decode);
  const Intrinsics& k = decoder.output_intrinsics();
  EXPECT_EQ(k.width, 320);
  EXPECT_EQ(k.height, 240);
  EXPECT_DOUBLE_EQ(k.fx, 262.5);
  EXPECT_DOUBLE_EQ(k.cx, 159.5);  // pixel centres: (319.5 + 0.5) / 2 - 0.5
  const DecodedFrame f = decoder.Decode(session.frames[10]);
  EXPECT_EQ(f.colour.size(), cv::Size(320, 240));
  ASSERT_EQ(f.depth.size(), cv::Size(320, 240));
  cv::Mat bgr, truth;
  synth::RenderFrame(synth::Scene::Make(options_.seed), k, session.groundtruth[10].world_from_cam, &bgr, &truth);
  const Agreement a = Compare(f.depth, truth);
  EXPECT_GE(a.within_1cm, 0.99);
  EXPECT_GE(a.coverage, 0.9);
  std::cerr << "decoded at scale 0.5: within 1 cm " << a.within_1cm << ", coverage " << a.coverage << "\n";
}

// An identity pose between identical cameras changes nothing.
TEST(DepthRegistration, IdentityBetweenIdenticalCamerasIsTheIdentity) {
  Intrinsics k;
  k.width = 64;
  k.height = 48;
  k.fx = k.fy = 60;
  k.cx = 31.5;
  k.cy = 23.5;
  cv::Mat depth(48, 64, CV_32FC1);
  cv::randu(depth, 0.5, 4.0);
  depth.at<float>(10, 10) = 0;
  const cv::Mat out = RegisterDepth(depth, PixelRays(k), k, Eigen::Isometry3d::Identity(), k);
  EXPECT_EQ(cv::norm(out, depth, cv::NORM_INF), 0.0);
}

}  // namespace
}  // namespace recon
