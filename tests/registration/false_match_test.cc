// False-match rates on a synthetic session with IMU (exact ground truth): predicted-window matching
// against brute force, before and after RANSAC (the claim: no false matches with prediction).
#include <gtest/gtest.h>

#include <cstdio>

#include "pipeline/synth/synth.h"
#include "stages/depth_filter/depth_filter.h"
#include "stages/registration/imu_prediction.h"
#include "stages/registration/matching.h"
#include "stages/registration/rigid_ransac.h"

namespace recon {
namespace {

struct Frame {
  double t;
  Eigen::Isometry3d world_from_cam;
  cv::Mat exact_depth;
  FrameFeatures features;
};

struct Rates {
  long matches = 0, false_matches = 0;
  double Rate() const { return matches ? static_cast<double>(false_matches) / matches : 0.0; }
};

// A match is false when the ground-truth projection of a's feature lands more than 5 px from b's, or
// their 3D points (from the exact depth) disagree by more than 3 cm.
bool IsFalse(const Frame& fa, const Frame& fb, const Match& m, const Intrinsics& K) {
  const Keypoint& ka = fa.features.keypoints[m.a];
  const Keypoint& kb = fb.features.keypoints[m.b];
  const float za = fa.exact_depth.at<float>(static_cast<int>(ka.y + 0.5f), static_cast<int>(ka.x + 0.5f));
  const float zb = fb.exact_depth.at<float>(static_cast<int>(kb.y + 0.5f), static_cast<int>(kb.x + 0.5f));
  if (za <= 0) return false;  // cannot be judged (nothing there in the exact render)
  const Eigen::Vector3d pa = fa.world_from_cam * K.Backproject(ka.x, ka.y, za);
  const Eigen::Vector3d in_b = fb.world_from_cam.inverse() * pa;
  if (in_b.z() <= 0) return true;
  if ((K.Project(in_b) - Eigen::Vector2d(kb.x, kb.y)).norm() > 5.0) return true;
  if (zb > 0 && (fb.world_from_cam * K.Backproject(kb.x, kb.y, zb) - pa).norm() > 0.03) return true;
  return false;
}

TEST(FalseMatchTest, PredictedWindowMatchingOnSyntheticImuSession) {
  synth::SynthOptions o;
  o.frames = 61;
  o.lap_duration = 12;  // ~0.45 m/s and ~30 deg/s: brisk handheld motion
  o.seed = 11;
  const synth::Scene scene = synth::Scene::Make(o.seed);
  const synth::Trajectory traj(o);
  const Intrinsics K = o.Camera();
  std::vector<ImuSample> imu;
  for (const synth::ImuSample& s : synth::SimulateImu(traj, o)) imu.push_back({s.t, s.gyro, s.accel});

  std::vector<Frame> frames;
  for (int i = 0; i < o.frames; i += 2) {  // every second frame: 15 Hz, larger motions
    Frame f;
    f.t = i / o.fps;
    f.world_from_cam = traj.WorldFromCam(f.t);
    cv::Mat bgr, cos;
    synth::RenderFrame(scene, K, f.world_from_cam, &bgr, &f.exact_depth, &cos);
    const cv::Mat noisy = FilterDepth(synth::ApplyDepthNoise(f.exact_depth, cos, o, i), DepthFilterOptions(), nullptr);
    f.features = ExtractOrb(bgr, noisy, K, OrbOptions());
    frames.push_back(std::move(f));
  }

  Rates brute, window, after_ransac;
  long window_inliers = 0, brute_inliers = 0;
  for (size_t k = 1; k + 1 < frames.size(); ++k) {
    const Frame& a = frames[k];
    const Frame& b = frames[k + 1];
    // The state a visual odometry would hand over: a's pose and the velocity of the last step.
    ImuState state;
    state.world_from_cam = a.world_from_cam;
    state.velocity = (a.world_from_cam.translation() - frames[k - 1].world_from_cam.translation()) / (a.t - frames[k - 1].t);
    state.gravity = synth::GravityWorld();
    const ImuPrediction p = PredictWithImu(imu, true, a.t, b.t, state, Eigen::Isometry3d::Identity(),
                                           Eigen::Matrix3d::Identity());
    ASSERT_TRUE(p.ok);
    const std::vector<Match> bf = MatchBruteForce(a.features, b.features, MatchOptions());
    const std::vector<Match> wm = MatchInWindow(a.features, b.features, p.T_i_j.inverse(), K, 15, MatchOptions());
    for (const Match& m : bf) {
      ++brute.matches;
      brute.false_matches += IsFalse(a, b, m, K);
    }
    for (const Match& m : wm) {
      ++window.matches;
      window.false_matches += IsFalse(a, b, m, K);
    }
    for (const auto* set : {&bf, &wm}) {
      std::vector<Correspondence> c;
      std::vector<const Match*> used;
      for (const Match& m : *set)
        if (a.features.has_depth[m.a] && b.features.has_depth[m.b]) {
          const Keypoint& ka = a.features.keypoints[m.a];
          const Keypoint& kb = b.features.keypoints[m.b];
          c.push_back({a.features.points[m.a].cast<double>(), b.features.points[m.b].cast<double>(),
                       Eigen::Vector2d(ka.x, ka.y), Eigen::Vector2d(kb.x, kb.y)});
          used.push_back(&m);
        }
      const RigidFit fit = EstimateRigidRansac(c, K, RansacOptions(), 1234 + k);
      ASSERT_TRUE(fit.ok) << fit.reason;
      (set == &wm ? window_inliers : brute_inliers) += static_cast<long>(fit.inliers.size());
      for (int idx : fit.inliers) {
        ++after_ransac.matches;
        after_ransac.false_matches += IsFalse(a, b, *used[static_cast<size_t>(idx)], K);
      }
    }
  }
  std::printf("false matches vs ground truth: brute force %ld/%ld = %.2f%%, predicted window %ld/%ld = %.2f%%; "
              "after RANSAC %ld/%ld; RANSAC inliers brute force %ld, window %ld\n",
              brute.false_matches, brute.matches, 100 * brute.Rate(), window.false_matches, window.matches,
              100 * window.Rate(), after_ransac.false_matches, after_ransac.matches, brute_inliers, window_inliers);
  RecordProperty("brute_force_false_rate", std::to_string(brute.Rate()));
  RecordProperty("window_false_rate", std::to_string(window.Rate()));
  EXPECT_GT(window.matches, 2000);
  EXPECT_LE(window.Rate(), 0.01);
  EXPECT_EQ(after_ransac.false_matches, 0);
  EXPECT_GE(window_inliers, brute_inliers * 95 / 100) << "the window must not lose inliers";
}

}  // namespace
}  // namespace recon
