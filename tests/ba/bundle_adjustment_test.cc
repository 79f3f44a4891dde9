// The bundle adjustment on scenes with known truth: tracks from matches,
// recovery of perturbed poses, the chi2 gate, the gauge, and the pose edges'
// effect on a keyframe that sees nothing.
#include <gtest/gtest.h>

#include <random>
#include <set>

#include "pipeline/core/rigid.h"
#include "stages/ba/bundle_adjustment.h"

namespace recon {
namespace {

TEST(BuildTracksTest, MatchesChainIntoOneTrackPerPoint) {
  // Feature 2 of keyframe 0 = feature 5 of keyframe 1 = feature 1 of
  // keyframe 2.
  const Tracks t = BuildTracks({4, 6, 3}, {{0, 1, {{2, 5}, {0, 0}}}, {1, 2, {{5, 1}}}});
  ASSERT_EQ(t.tracks.size(), 2u);
  EXPECT_EQ(t.refused, 0u);
  std::vector<std::pair<int, int>> three = {{0, 2}, {1, 5}, {2, 1}};
  const bool first_is_three = t.tracks[0].size() == 3;
  EXPECT_EQ(first_is_three ? t.tracks[0] : t.tracks[1], three);
}

TEST(BuildTracksTest, AMatchThatWouldPutTwoFeaturesOfOneKeyframeInATrackIsRefused) {
  // 0:1 - 1:1 - 2:1 and then 2:2 - 0:1 would give keyframe 2 two features in
  // the track.
  const Tracks t = BuildTracks({3, 3, 3}, {{0, 1, {{1, 1}}}, {1, 2, {{1, 1}}}, {0, 2, {{1, 2}}}});
  EXPECT_EQ(t.refused, 1u);
  ASSERT_EQ(t.tracks.size(), 1u);
  for (const auto& track : t.tracks) {
    std::set<int> keyframes;
    for (const auto& [k, f] : track) EXPECT_TRUE(keyframes.insert(k).second) << "keyframe " << k << " twice";
  }
}

// A ring of cameras looking at points on a sphere, observations with pixel and
// depth noise.
struct Scene {
  BaProblem truth;
  BaProblem start;
};

Scene MakeScene(int cameras, int points, double pose_noise, double outlier_fraction, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> n01(0, 1);
  std::uniform_real_distribution<double> u01(0, 1);
  Scene s;
  BaProblem& p = s.truth;
  p.K = Intrinsics();
  for (int c = 0; c < cameras; ++c) {
    // Cameras on a short arc, looking along +z at a cloud 2 m ahead.
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.translation() = Eigen::Vector3d(0.05 * c, 0.01 * std::sin(c), 0);
    T.linear() = Eigen::AngleAxisd(0.02 * c, Eigen::Vector3d::UnitY()).toRotationMatrix();
    p.poses.push_back(T);
  }
  // Each draw is its own statement (z first, as g++ evaluated the arguments): C++ leaves the order of
  // evaluating a call's arguments unspecified, and clang goes x first, which drew another scene.
  for (int k = 0; k < points; ++k) {
    const double z = u01(rng), y = u01(rng), x = u01(rng);
    p.landmarks.push_back(Eigen::Vector3d(x * 2 - 0.6, y * 1.4 - 0.7, 1.5 + z));
  }
  for (int l = 0; l < points; ++l) {
    for (int c = 0; c < cameras; ++c) {
      const Eigen::Vector3d x = p.poses[c].inverse() * p.landmarks[l];
      const Eigen::Vector2d px = p.K.Project(x);
      if (px.x() < 0 || px.y() < 0 || px.x() >= 640 || px.y() >= 480) continue;
      BaObservation o;
      o.keyframe = c;
      o.landmark = l;
      o.pixel_sigma = 1;
      const double noise_y = n01(rng), noise_x = n01(rng);
      o.pixel = px + Eigen::Vector2d(noise_x, noise_y);
      o.depth_sigma = 0.003 * x.z() * x.z();
      o.depth = x.z() + o.depth_sigma * n01(rng);
      if (u01(rng) < outlier_fraction) o.pixel += Eigen::Vector2d(40 + 40 * u01(rng), -30);
      p.observations.push_back(o);
    }
  }
  p.inlier.assign(p.observations.size(), 1);
  s.start = p;
  for (size_t c = 1; c < p.poses.size(); ++c) {
    Eigen::Matrix<double, 6, 1> xi;
    for (int k = 0; k < 6; ++k) xi[k] = pose_noise * n01(rng) * (k < 3 ? 1.0 : 0.5);
    s.start.poses[c] = p.poses[c] * ExpSE3(xi);
  }
  for (auto& X : s.start.landmarks) {
    const double z = n01(rng), y = n01(rng), x = n01(rng);
    X += 0.01 * Eigen::Vector3d(x, y, z);
  }
  return s;
}

double MaxPoseError(const BaProblem& a, const BaProblem& b) {
  double worst = 0;
  for (size_t c = 0; c < a.poses.size(); ++c) worst = std::max(worst, TranslationM(a.poses[c].inverse() * b.poses[c]));
  return worst;
}

TEST(SolveBundleTest, RecoversPerturbedPosesToMillimetres) {
  Scene s = MakeScene(8, 300, 0.02, 0.0, 1);
  const double before = MaxPoseError(s.truth, s.start);
  std::vector<uint8_t> free(8, 1);
  free[0] = 0;
  const BaReport r = SolveBundle(BaSolveOptions(), free, std::vector<uint8_t>(300, 1), &s.start);
  ASSERT_TRUE(r.ok) << r.message;
  EXPECT_GT(before, 0.02);
  // The statistical precision of this narrow-baseline scene is a few mm
  // (started from the truth, the adjustment ends ~4 mm away, at a lower cost
  // than the truth's): the start's error must be gone.
  EXPECT_LT(MaxPoseError(s.truth, s.start), 0.006);
  double at_truth = 0, at_end = 0;
  for (size_t k = 0; k < s.truth.observations.size(); ++k) {
    at_truth += ObservationChi2(s.truth, s.truth.observations[k], true);
    at_end += ObservationChi2(s.start, s.start.observations[k], true);
  }
  EXPECT_LE(at_end, at_truth);  // the optimum fits the noisy observations at
                                // least as well as the truth
  EXPECT_LT(r.rms_after_px, r.rms_before_px);
  EXPECT_LT(r.rms_after_px, 1.8);  // ~sqrt(2) px of noise per observation
  EXPECT_EQ(r.poses, 7u);
  // The first pose is the gauge: untouched.
  EXPECT_TRUE(s.start.poses[0].isApprox(s.truth.poses[0], 1e-12));
}

TEST(SolveBundleTest, TheChi2GateRemovesGrossOutliers) {
  Scene s = MakeScene(8, 300, 0.01, 0.05, 2);
  std::vector<uint8_t> free(8, 1);
  free[0] = 0;
  const BaReport r = SolveBundle(BaSolveOptions(), free, std::vector<uint8_t>(300, 1), &s.start);
  ASSERT_TRUE(r.ok) << r.message;
  size_t gross = 0, caught = 0;
  for (size_t k = 0; k < s.start.observations.size(); ++k) {
    const BaObservation& o = s.truth.observations[k];
    double e = 0;
    ObservationChi2(s.truth, o, false, &e);
    if (e > 20) {
      ++gross;
      caught += s.start.inlier[k] == 0;
    }
  }
  ASSERT_GT(gross, 20u);
  EXPECT_EQ(caught, gross);
  EXPECT_GE(r.outliers, gross);
  EXPECT_LT(r.outliers, gross + s.start.observations.size() / 20);  // few inliers lost (p = 0.05 gate)
  EXPECT_LT(MaxPoseError(s.truth, s.start), 0.006);
}

TEST(SolveBundleTest, APoseEdgeCarriesAKeyframeWithoutObservations) {
  Scene s = MakeScene(6, 200, 0.01, 0.0, 3);
  // Keyframe 5 loses its observations; an edge from keyframe 4 with its true
  // relative pose holds it.
  std::vector<BaObservation> kept;
  for (const BaObservation& o : s.start.observations)
    if (o.keyframe != 5) kept.push_back(o);
  s.start.observations = kept;
  s.start.inlier.assign(kept.size(), 1);
  Information6 info = Information6::Identity() * 1e4;
  s.start.edges.push_back({4, 5, s.truth.poses[4].inverse() * s.truth.poses[5], info});
  std::vector<uint8_t> free(6, 1);
  free[0] = 0;
  const BaReport r = SolveBundle(BaSolveOptions(), free, std::vector<uint8_t>(200, 1), &s.start);
  ASSERT_TRUE(r.ok) << r.message;
  EXPECT_LT(TranslationM(s.truth.poses[5].inverse() * s.start.poses[5]), 0.003);
  EXPECT_LT(PoseEdgeChi2(s.start, s.start.edges[0]), 1.0);
}

TEST(SolveBundleTest, HeldPosesStayAndInactiveLandmarksAreLeftOut) {
  Scene s = MakeScene(6, 200, 0.01, 0.0, 4);
  const BaProblem start = s.start;
  std::vector<uint8_t> free = {0, 0, 0, 1, 1, 0};
  std::vector<uint8_t> active(200, 1);
  active[7] = 0;
  const BaReport r = SolveBundle(BaSolveOptions(), free, active, &s.start);
  ASSERT_TRUE(r.ok) << r.message;
  for (int c : {0, 1, 2, 5}) EXPECT_TRUE(s.start.poses[c].isApprox(start.poses[c], 1e-12)) << c;
  EXPECT_EQ(s.start.landmarks[7], start.landmarks[7]);
  EXPECT_LT(TranslationM(s.truth.poses[3].inverse() * s.start.poses[3]),
            0.5 * TranslationM(s.truth.poses[3].inverse() * start.poses[3]));
}

}  // namespace
}  // namespace recon
