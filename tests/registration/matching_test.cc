// Matching on the real TUM fr1/desk pairs of sample_data checked against the ground-truth poses
// (the claim: the predicted window keeps the true matches and drops the false ones; the
// fr3/teddy pairs are matching_teddy_test.cc, label shared), and the options on constructed
// descriptors whose distances are known exactly.
#include <gtest/gtest.h>
#include <opencv2/core.hpp>

#include <string>
#include <vector>

#include "pipeline/core/trajectory_io.h"
#include "stages/decode/sensor_presets.h"
#include "stages/registration/matching.h"
#include "tests/registration/matching_support.h"
#include "tests/support/test_support.h"

namespace recon {
namespace {

// Any 640 x 480 pinhole: TUM fr3's.
Intrinsics Fr3Intrinsics() { return FindSensorPreset("tum_fr3")->intrinsics; }

// TUM fr1 (Kinect): the desk images are distorted, and undistorted on loading.
Intrinsics DeskIntrinsics() { return FindSensorPreset("tum_fr1")->intrinsics; }

// The eight consecutive pairs of the nine desk frames (rgb.txt with depth.txt), predicted with the
// raw ground truth and judged against the corrected one. Teddy's limits (PairLimits' defaults, 1%
// overall) hold unchanged; measured: 457-540 brute-force matches and 438-501 window inliers a pair,
// every brute-force inlier kept, at most 5 false window matches a pair (1.1%), 0.37% overall.
TEST(MatchDeskTest, WindowKeepsBruteForceInliersAndDropsFalseMatches) {
  const auto dir = test::SampleDataDir() / "rgbd_dataset_freiburg1_desk_9frames";
  const std::vector<test::TumPair> pairs = test::AssociateLists(dir);
  ASSERT_EQ(pairs.size(), 9u);
  const std::vector<StampedPose> gt = ReadTumTrajectory(dir / "groundtruth.txt");
  const Intrinsics K = DeskIntrinsics().Undistorted();
  test::MatchTally tally;
  std::vector<test::PosedFeatures> frames;
  for (const test::TumPair& p : pairs) frames.push_back(test::LoadPosedFeatures(dir, p, DeskIntrinsics(), gt));
  for (size_t k = 0; k + 1 < frames.size(); ++k)
    test::CheckWindowOnPair(frames[k], frames[k + 1], K, std::to_string(k), test::PairLimits(), &tally);
  test::PrintTally("desk", tally);
  EXPECT_LE(tally.window_false, 0.01 * tally.window_judged);
}

// Features at the given pixels with the given descriptors; every feature has depth 1 m.
FrameFeatures Make(const std::vector<Eigen::Vector2f>& px, const std::vector<cv::Mat>& rows) {
  FrameFeatures f;
  f.width = 640, f.height = 480;
  f.descriptors = cv::Mat(0, 32, CV_8UC1);
  const Intrinsics K = Fr3Intrinsics();
  for (size_t k = 0; k < px.size(); ++k) {
    Keypoint kp;
    kp.x = px[k].x(), kp.y = px[k].y();
    f.keypoints.push_back(kp);
    f.descriptors.push_back(rows[k]);
    f.points.push_back(K.Backproject(kp.x, kp.y, 1.0).cast<float>());
    f.has_depth.push_back(1);
  }
  return f;
}

// A descriptor of zeros with its first `bits` bits set.
cv::Mat Bits(int bits) {
  cv::Mat d(1, 32, CV_8UC1, cv::Scalar(0));
  for (int k = 0; k < bits; ++k) d.at<uint8_t>(0, k / 8) |= static_cast<uint8_t>(1u << (k % 8));
  return d;
}

// `bits` set starting at bit 128 (disjoint from Bits() patterns of up to 128 bits).
cv::Mat HighBits(int bits) {
  cv::Mat d(1, 32, CV_8UC1, cv::Scalar(0));
  for (int k = 128; k < 128 + bits; ++k) d.at<uint8_t>(0, k / 8) |= static_cast<uint8_t>(1u << (k % 8));
  return d;
}

TEST(MatchTest, HammingDistanceCountsDifferingBits) {
  cv::Mat x = Bits(0), y = Bits(256);
  EXPECT_EQ(HammingDistance(x.data, y.data), 256);
  EXPECT_EQ(HammingDistance(Bits(37).data, Bits(5).data), 32);
  EXPECT_EQ(HammingDistance(Bits(7).data, HighBits(9).data), 16);
}

TEST(MatchTest, RatioTest) {
  const FrameFeatures a = Make({{100, 100}}, {Bits(0)});
  // Candidates at 10 and 12 bits: 10 < 0.9 * 12 passes, 10 < 0.8 * 12 does not.
  const FrameFeatures b = Make({{100, 100}, {105, 100}}, {Bits(10), HighBits(12)});
  MatchOptions o;
  o.ratio = 0.9;
  ASSERT_EQ(MatchBruteForce(a, b, o).size(), 1u);
  EXPECT_EQ(MatchBruteForce(a, b, o)[0].b, 0);
  EXPECT_EQ(MatchBruteForce(a, b, o)[0].distance, 10);
  o.ratio = 0.8;
  EXPECT_TRUE(MatchBruteForce(a, b, o).empty());
  EXPECT_TRUE(MatchInWindow(a, b, Eigen::Isometry3d::Identity(), Fr3Intrinsics(), 15, o).empty());
  // The window only sees its own candidates: with the second one 50 px away it passes.
  const FrameFeatures far = Make({{100, 100}, {150, 100}}, {Bits(10), HighBits(12)});
  EXPECT_EQ(MatchInWindow(a, far, Eigen::Isometry3d::Identity(), Fr3Intrinsics(), 15, o).size(), 1u);
  // A lone candidate passes whatever the ratio.
  EXPECT_EQ(MatchBruteForce(a, Make({{10, 10}}, {Bits(40)}), o).size(), 1u);
  // ratio = 1 switches the test off: even an exact tie is accepted, and goes to the lower index (b1
  // lies in an earlier grid cell than b0, so the window visits it first).
  const FrameFeatures tie = Make({{100, 110}, {100, 95}}, {Bits(10), HighBits(10)});
  EXPECT_TRUE(MatchBruteForce(a, tie, o).empty());
  o.ratio = 1;
  ASSERT_EQ(MatchBruteForce(a, tie, o).size(), 1u);
  EXPECT_EQ(MatchBruteForce(a, tie, o)[0].b, 0);
  ASSERT_EQ(MatchInWindow(a, tie, Eigen::Isometry3d::Identity(), Fr3Intrinsics(), 15, o).size(), 1u);
  EXPECT_EQ(MatchInWindow(a, tie, Eigen::Isometry3d::Identity(), Fr3Intrinsics(), 15, o)[0].b, 0);
}

TEST(MatchTest, MutualCheck) {
  // Both features of a prefer b0; b0 prefers a1 (distance 3 against 6), so only (1, 0) is mutual.
  const FrameFeatures a = Make({{100, 100}, {104, 100}}, {Bits(6), Bits(3)});
  const FrameFeatures b = Make({{102, 100}, {300, 300}}, {Bits(0), HighBits(100)});
  MatchOptions o;
  o.ratio = 1;
  const std::vector<Match> mutual = MatchBruteForce(a, b, o);
  ASSERT_EQ(mutual.size(), 1u);
  EXPECT_EQ(mutual[0].a, 1);
  EXPECT_EQ(mutual[0].b, 0);
  EXPECT_EQ(MatchInWindow(a, b, Eigen::Isometry3d::Identity(), Fr3Intrinsics(), 15, o).size(), 1u);
  o.mutual = false;
  const std::vector<Match> all = MatchBruteForce(a, b, o);
  ASSERT_EQ(all.size(), 2u);
  EXPECT_EQ(all[0].a, 0);
  EXPECT_EQ(all[0].b, 0);
  EXPECT_EQ(all[1].a, 1);
  EXPECT_EQ(MatchInWindow(a, b, Eigen::Isometry3d::Identity(), Fr3Intrinsics(), 15, o).size(), 2u);
  // In the window, a1 sits beyond b0's radius, so b0's only candidate is a0 and the pair is mutual there.
  const FrameFeatures a_far = Make({{100, 100}, {140, 100}}, {Bits(6), Bits(3)});
  o.mutual = true;
  const std::vector<Match> w = MatchInWindow(a_far, b, Eigen::Isometry3d::Identity(), Fr3Intrinsics(), 15, o);
  ASSERT_EQ(w.size(), 1u);
  EXPECT_EQ(w[0].a, 0);
}

TEST(MatchTest, DistanceThresholdIsInclusive) {
  const FrameFeatures a = Make({{100, 100}}, {Bits(0)});
  const FrameFeatures b = Make({{100, 100}}, {Bits(40)});
  MatchOptions o;
  o.max_distance = 40;
  EXPECT_EQ(MatchBruteForce(a, b, o).size(), 1u);
  EXPECT_EQ(MatchInWindow(a, b, Eigen::Isometry3d::Identity(), Fr3Intrinsics(), 15, o).size(), 1u);
  o.max_distance = 39;
  EXPECT_TRUE(MatchBruteForce(a, b, o).empty());
  EXPECT_TRUE(MatchInWindow(a, b, Eigen::Isometry3d::Identity(), Fr3Intrinsics(), 15, o).empty());
}

TEST(MatchTest, WindowSkipsUnprojectableFeatures) {
  const FrameFeatures b = Make({{320, 240}}, {Bits(0)});
  FrameFeatures a = Make({{320, 240}}, {Bits(1)});
  const Intrinsics K = Fr3Intrinsics();
  const MatchOptions o;
  EXPECT_EQ(MatchInWindow(a, b, Eigen::Isometry3d::Identity(), K, 15, o).size(), 1u);
  // The point 1 m ahead moved 2 m back: behind the camera.
  EXPECT_TRUE(MatchInWindow(a, b, Eigen::Isometry3d(Eigen::Translation3d(0, 0, -2)), K, 15, o).empty());
  // Moved 1 m sideways: projects 535 px right, outside the image.
  EXPECT_TRUE(MatchInWindow(a, b, Eigen::Isometry3d(Eigen::Translation3d(1, 0, 0)), K, 15, o).empty());
  // Moved 20 px' worth: outside the 15 px window, inside a 25 px one.
  const Eigen::Isometry3d shift(Eigen::Translation3d(20 / K.fx, 0, 0));
  EXPECT_TRUE(MatchInWindow(a, b, shift, K, 15, o).empty());
  EXPECT_EQ(MatchInWindow(a, b, shift, K, 25, o).size(), 1u);
  a.has_depth[0] = 0;
  a.points[0].setZero();
  EXPECT_TRUE(MatchInWindow(a, b, Eigen::Isometry3d::Identity(), K, 15, o).empty());
  EXPECT_EQ(MatchBruteForce(a, b, o).size(), 1u);  // brute force does not need depth
}

TEST(MatchTest, EmptyInputsGiveNoMatches) {
  const FrameFeatures empty = Make({}, {});
  const FrameFeatures one = Make({{100, 100}}, {Bits(0)});
  const Intrinsics K = Fr3Intrinsics();
  for (const auto* pair : {&empty, &one}) {
    const FrameFeatures& other = pair == &empty ? one : empty;
    EXPECT_TRUE(MatchBruteForce(*pair, other, MatchOptions()).empty());
    EXPECT_TRUE(MatchInWindow(*pair, other, Eigen::Isometry3d::Identity(), K, 15, MatchOptions()).empty());
  }
  EXPECT_TRUE(MatchBruteForce(empty, empty, MatchOptions()).empty());
  EXPECT_TRUE(MatchBruteForce(FrameFeatures(), FrameFeatures(), MatchOptions()).empty());
  EXPECT_TRUE(MatchInWindow(FrameFeatures(), FrameFeatures(), Eigen::Isometry3d::Identity(), K, 15, MatchOptions())
                  .empty());
}

TEST(MatchTest, OptionsAreChecked) {
  auto key_of = [](const MatchOptions& o) {
    try {
      o.Check();
    } catch (const OptionError& e) {
      return e.key();
    }
    return std::string();
  };
  MatchOptions o;
  EXPECT_EQ(key_of(o), "");
  o.max_distance = 129;
  EXPECT_EQ(key_of(o), "max_distance");
  o = MatchOptions(), o.max_distance = 0;
  EXPECT_EQ(key_of(o), "max_distance");
  o = MatchOptions(), o.ratio = 0;
  EXPECT_EQ(key_of(o), "ratio");
  o = MatchOptions(), o.ratio = 1.01;
  EXPECT_EQ(key_of(o), "ratio");
  o = MatchOptions(), o.window_radius = 0;
  EXPECT_EQ(key_of(o), "window_radius");
  o = MatchOptions(), o.min_matches = 2;
  EXPECT_EQ(key_of(o), "min_matches");
  o = MatchOptions();
  EXPECT_EQ(FieldNames([&](OptionVisitor& v) { o.Describe(v); }).size(), 5u);
}

}  // namespace
}  // namespace recon
