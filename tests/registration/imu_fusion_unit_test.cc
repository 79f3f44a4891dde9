// ImuOdometry (calibration from the chain, IMU estimates, bridging) and the pair vote, on the synthetic
// trajectory with its default IMU noise and accelerometer bias and an injected gyro bias (pipeline/synth:
// IMU frame = camera frame); the vision poses are exact.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <vector>

#include "pipeline/synth/synth.h"
#include "stages/registration/imu_odometry.h"
#include "stages/registration/pair_vote.h"
#include "stages/registration/register_3d.h"
#include "tests/support/synth_imu.h"

namespace recon {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kFps = 30;

using test::RotationErrorDeg;

// A session with the synthetic IMU (noise off, gyro bias on, no accelerometer bias) and the camera
// poses of its frames in the first camera's frame (the chain's world).
struct Fixture {
  SessionInfo session;
  std::vector<Eigen::Isometry3d, Eigen::aligned_allocator<Eigen::Isometry3d>> poses;
  std::vector<double> times;
  Eigen::Vector3d gyro_bias = Eigen::Vector3d::Zero();
  Eigen::Vector3d gravity_world = Eigen::Vector3d::Zero();  // in the first camera's frame
};

Fixture MakeFixture(int frames) {
  synth::SynthOptions o;
  o.frames = frames;
  o.lap_duration = 10;
  o.gyro_bias = 0.004;  // rad/s per axis; noise densities and the 0.02 m/s^2 accelerometer bias as synthesised
  const synth::Trajectory traj(o);
  Fixture f;
  for (const synth::ImuSample& s : synth::SimulateImu(traj, o)) f.session.imu.push_back({s.t, s.gyro, s.accel});
  f.session.imu_has_gyro = true;
  f.gyro_bias = synth::GyroBias(o);
  const Eigen::Isometry3d first_inv = traj.WorldFromCam(0).inverse();
  for (int k = 0; k < frames; ++k) {
    f.times.push_back(k / kFps);
    f.poses.push_back(first_inv * traj.WorldFromCam(k / kFps));
  }
  f.gravity_world = first_inv.linear() * synth::GravityWorld();
  return f;
}

ImuOptions Unfiltered() {
  ImuOptions o;
  o.filter.cutoff_hz = 0;
  return o;
}

TEST(ImuOdometryTest, CalibratesTheGyroBiasFromTrustedPairsAndPredictsThePairs) {
  const Fixture f = MakeFixture(120);
  ImuOdometry odo(f.session, Unfiltered(), ImuCalibrationOptions(), f.gravity_world);
  ImuPairEstimate last;
  double worst_t = 0, worst_r = 0;
  for (size_t k = 0; k < f.poses.size(); ++k) {
    if (k > 0) {
      last = odo.Relative(k - 1, f.times[k]);
      if (k > 45) {  // after the first calibrations
        ASSERT_TRUE(last.ok) << k << ": " << last.reason;
        const Eigen::Isometry3d truth = f.poses[k - 1].inverse() * f.poses[k];
        worst_t = std::max(worst_t, (last.T_i_j.translation() - truth.translation()).norm());
        worst_r = std::max(worst_r, RotationErrorDeg(last.T_i_j.linear(), truth.linear()));
      }
    }
    odo.AddFrame(f.times[k], f.poses[k], f.poses[k], k > 0, last);
  }
  ASSERT_FALSE(odo.calibrations().empty());
  EXPECT_TRUE(odo.current().gyro_ok);
  EXPECT_LT((odo.current().gyro_bias - f.gyro_bias).norm(), 0.1 * f.gyro_bias.norm())
      << odo.current().gyro_bias.transpose() << " vs " << f.gyro_bias.transpose();
  EXPECT_LT((odo.current().gravity_world - f.gravity_world).norm(), 0.05);
  std::printf("gyro bias error %.2e rad/s of %.2e; worst pair %.2e m, %.4f deg\n",
              (odo.current().gyro_bias - f.gyro_bias).norm(), f.gyro_bias.norm(), worst_t, worst_r);
  EXPECT_LT(worst_t, 0.001) << "m per pair";
  EXPECT_LT(worst_r, 0.01) << "deg per pair";
}

// The accelerometer bias is not estimated: alone it gives 1/2 |b_a| T^2 = 1.7 cm after 1 s (0.02 m/s^2 per
// axis); 3 cm allows for that and the velocity and gravity errors at the start of the gap.
TEST(ImuOdometryTest, BridgesOneSecondWithoutVisionWithinThreeCentimetres) {
  const Fixture f = MakeFixture(120);
  ImuOdometry odo(f.session, Unfiltered(), ImuCalibrationOptions(), f.gravity_world);
  constexpr size_t kVisionUntil = 75;  // 2.5 s of vision, then 1 s of IMU alone
  Eigen::Isometry3d chain = f.poses[0];
  ImuPairEstimate last;
  for (size_t k = 0; k <= kVisionUntil + 30; ++k) {
    if (k > 0) last = odo.Relative(k - 1, f.times[k]);
    if (k <= kVisionUntil) {
      chain = f.poses[k];
    } else {
      ASSERT_TRUE(last.ok) << k << ": " << last.reason;
      chain = chain * last.T_i_j;
    }
    odo.AddFrame(f.times[k], chain, chain, k > 0 && k <= kVisionUntil, last);
  }
  const double error = (chain.translation() - f.poses[kVisionUntil + 30].translation()).norm();
  std::printf("after 1 s on the IMU: %.4f m, %.4f deg\n", error,
              RotationErrorDeg(chain.linear(), f.poses[kVisionUntil + 30].linear()));
  EXPECT_LT(error, 0.03) << "m after 1 s on the IMU";
  EXPECT_LT(RotationErrorDeg(chain.linear(), f.poses[kVisionUntil + 30].linear()), 0.1);
}

TEST(ImuOdometryTest, NoGyroGivesNoEstimateWithAReason) {
  Fixture f = MakeFixture(10);
  f.session.imu_has_gyro = false;
  ImuOdometry odo(f.session, Unfiltered(), ImuCalibrationOptions(), f.gravity_world);
  odo.AddFrame(f.times[0], f.poses[0], f.poses[0], false, ImuPairEstimate());
  const ImuPairEstimate e = odo.Relative(0, f.times[1]);
  EXPECT_FALSE(e.ok);
  EXPECT_EQ(e.reason, "no gyro");
}

Edge PairEdge(const Eigen::Isometry3d& T2d, const Eigen::Isometry3d& T3d) {
  Edge e2d, e3d;
  e2d.ok = e3d.ok = true;
  e2d.method = "2d";
  e3d.method = "3d";
  e2d.T_i_j = T2d;
  e3d.T_i_j = T3d;
  e2d.information = Information6::Identity() * 1e4;
  e3d.information = Information6::Identity() * 2e4;
  e2d.quality = 0.8;
  e3d.quality = 0.9;
  Edge pair = e3d;
  pair.method = "combined";
  pair.estimate_2d = EstimateOf(e2d);
  pair.estimate_3d = EstimateOf(e3d);
  pair.combination = Combination::kAgree;
  return pair;
}

Eigen::Isometry3d Moved(double x, double yaw_deg) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = Eigen::Vector3d(x, 0, 0);
  T.linear() = Eigen::AngleAxisd(yaw_deg * kPi / 180, Eigen::Vector3d::UnitY()).toRotationMatrix();
  return T;
}

ImuPairEstimate ImuAt(const Eigen::Isometry3d& T) {
  ImuPairEstimate imu;
  imu.ok = true;
  imu.T_i_j = T;
  imu.information = Information6::Identity() * 1e6;
  return imu;
}

TEST(PairVoteTest, ReadsBothVisionEstimatesFromTheEdge) {
  const VisionEstimates v = VisionEstimatesOf(PairEdge(Moved(0.02, 1), Moved(0.021, 1)));
  ASSERT_TRUE(v.e2d && v.e3d);
  EXPECT_DOUBLE_EQ(v.e2d->quality, 0.8);
  EXPECT_DOUBLE_EQ(v.e3d->quality, 0.9);
  EXPECT_DOUBLE_EQ(v.e3d->information(0, 0), 2e4);
  EXPECT_NEAR(v.e2d->T_i_j.translation().x(), 0.02, 1e-12);
}

TEST(PairVoteTest, AnEstimateWithoutQualityIsNeverAFallback) {
  // 2D and 3D disagree and there is no IMU: the vote falls back to the better vision estimate that
  // passes its quality gate. A 3D estimate that recorded no fitness must not win as if it were perfect.
  Edge pair = PairEdge(Moved(0.02, 1), Moved(0.30, 12));
  const PairDecision with_quality = DecidePair(pair, ImuPairEstimate(), 10.0, VoteOptions());
  EXPECT_EQ(with_quality.vote.rule, "3d_fallback") << with_quality.vote.reason;
  pair.estimate_3d->quality.reset();
  const VisionEstimates v = VisionEstimatesOf(pair);
  ASSERT_TRUE(v.e3d);
  EXPECT_EQ(v.e3d->quality, 0.0);
  const PairDecision without = DecidePair(pair, ImuPairEstimate(), 10.0, VoteOptions());
  EXPECT_EQ(without.vote.rule, "2d_fallback") << without.vote.reason;
}

TEST(PairVoteTest, AgreeingImuVotesButAddsNoInformationToVision) {
  const Edge pair = PairEdge(Moved(0.020, 1.0), Moved(0.021, 1.0));
  const PairDecision d = DecidePair(pair, ImuAt(Moved(0.025, 1.3)), 0.033, VoteOptions());
  EXPECT_EQ(d.vote.rule, "all_agree");
  EXPECT_EQ(d.vote.used.size(), 3u);
  EXPECT_TRUE(d.uses_vision);
  EXPECT_TRUE(d.trusted);
  // The information is the vision estimates' sum, and the IMU (5 mm, 0.3 deg off) does not pull the result.
  EXPECT_NEAR(d.vote.information(0, 0), 3e4, 1e-3);
  EXPECT_NEAR(d.vote.information(4, 4), 3e4, 1e-3);
  EXPECT_NEAR(d.vote.T_i_j.translation().x(), (0.020 * 1e4 + 0.021 * 2e4) / 3e4, 1e-5);
  EXPECT_LT(RotationErrorDeg(d.vote.T_i_j.linear(), Moved(0, 1.0).linear()), 1e-4);
}

TEST(PairVoteTest, VisionFailureLeavesTheImuAloneAndUntrusted) {
  Edge failed;
  failed.method = "combined";
  failed.estimate_2d = PairEstimate();
  failed.estimate_3d = PairEstimate();
  failed.combination = Combination::kBothFailed;
  failed.combination_note = "both failed";
  const PairDecision d = DecidePair(failed, ImuAt(Moved(0.02, 1)), 0.2, VoteOptions());
  EXPECT_EQ(d.vote.rule, "single");
  EXPECT_FALSE(d.uses_vision);
  EXPECT_FALSE(d.trusted);
  Edge recorded = failed;
  RecordDecision(d, ImuAt(Moved(0.02, 1)), &recorded);
  ASSERT_TRUE(recorded.vote && recorded.imu);
  EXPECT_EQ(recorded.vote->rule, "single");
  EXPECT_TRUE(recorded.imu->ok);
  // The JSON form keeps them under diagnostics, and reads back.
  const nlohmann::json j = EdgeToJson(recorded);
  EXPECT_EQ(j["diagnostics"]["vote"]["rule"], "single");
  EXPECT_TRUE(j["diagnostics"]["imu"]["ok"].get<bool>());
  const Edge back = EdgeFromJson(j);
  ASSERT_TRUE(back.vote && back.imu);
  EXPECT_EQ(back.vote->rule, "single");
  EXPECT_EQ(back.imu->T_i_j.matrix(), recorded.imu->T_i_j.matrix());
  EXPECT_EQ(EdgeToJson(back), j);
}

TEST(PairVoteTest, ImuDisagreeingWithTwoAgreeingVisionEstimatesIsDropped) {
  const Edge pair = PairEdge(Moved(0.020, 1.0), Moved(0.021, 1.0));
  const PairDecision d = DecidePair(pair, ImuAt(Moved(0.10, 1.0)), 0.033, VoteOptions());
  EXPECT_EQ(d.vote.rule, "drop_imu");
  EXPECT_TRUE(d.trusted);
  EXPECT_NEAR(d.vision_T_i_j.translation().x(), d.vote.T_i_j.translation().x(), 1e-9);
}

}  // namespace
}  // namespace recon
