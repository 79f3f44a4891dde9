// Tests of the IMU motion prediction against the synthetic trajectory, whose IMU samples are exact
// when noise and biases are off (pipeline/synth: world z up, gravity (0, 0, -9.81), IMU frame = camera).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <vector>

#include "pipeline/synth/synth.h"
#include "stages/registration/imu_prediction.h"
#include "tests/support/synth_imu.h"

namespace recon {
namespace {

using test::RotationErrorDeg;
using test::ToSessionSamples;

using test::NoiseFreeImuOptions;

constexpr double kPi = 3.14159265358979323846;

Eigen::Isometry3d Relative(const synth::Trajectory& traj, double t_i, double t_j) {
  return traj.WorldFromCam(t_i).inverse() * traj.WorldFromCam(t_j);
}

ImuState GroundTruthState(const synth::Trajectory& traj, double t) {
  const synth::TrajectoryState st = traj.State(t);
  ImuState s;
  s.world_from_cam = st.world_from_cam;
  s.velocity = st.velocity;
  s.gravity = synth::GravityWorld();
  return s;
}

// Errors of a predicted relative pose against the truth: metres and degrees.
struct PoseError {
  double translation, rotation;
};
PoseError Compare(const Eigen::Isometry3d& est, const Eigen::Isometry3d& truth) {
  return {(est.translation() - truth.translation()).norm(), RotationErrorDeg(est.linear(), truth.linear())};
}

TEST(ImuPrediction, IntegrateGyroMatchesGroundTruthOverOneSecond) {
  const synth::SynthOptions o = NoiseFreeImuOptions();
  const synth::Trajectory traj(o);
  const std::vector<ImuSample> imu = ToSessionSamples(synth::SimulateImu(traj, o));
  double worst = 0;
  // Ends on samples and between them (interpolated).
  for (double t0 : {0.0, 1.0, 1.0123, 2.4567}) {
    bool ok = false;
    const Eigen::Matrix3d R = IntegrateGyro(imu, t0, t0 + 1.0, Eigen::Vector3d::Zero(), &ok);
    ASSERT_TRUE(ok);
    const double err = RotationErrorDeg(R, Relative(traj, t0, t0 + 1.0).linear());
    EXPECT_LT(err, 0.1) << "t0 " << t0;
    worst = std::max(worst, err);
  }
  std::printf("gyro over 1 s: worst rotation error %.5f deg\n", worst);
}

TEST(ImuPrediction, PredictsGroundTruthMotionOverAFrameAndHalfASecond) {
  const synth::SynthOptions o = NoiseFreeImuOptions();
  const synth::Trajectory traj(o);
  const std::vector<ImuSample> imu = ToSessionSamples(synth::SimulateImu(traj, o));
  for (double span : {1.0 / 30, 0.5}) {
    PoseError worst{0, 0};
    double worst_velocity = 0;
    for (double t_i : {0.0, 0.7, 1.5111, 3.2}) {
      const double t_j = t_i + span;
      const ImuPrediction p = PredictWithImu(imu, true, t_i, t_j, GroundTruthState(traj, t_i),
                                             Eigen::Isometry3d::Identity(), Eigen::Matrix3d::Identity());
      ASSERT_TRUE(p.ok);
      EXPECT_GE(p.samples, static_cast<int>(span * o.imu_rate));
      const PoseError e = Compare(p.T_i_j, Relative(traj, t_i, t_j));
      EXPECT_LT(e.translation, 0.01) << "span " << span << " t_i " << t_i;
      EXPECT_LT(e.rotation, 0.1) << "span " << span << " t_i " << t_i;
      worst = {std::max(worst.translation, e.translation), std::max(worst.rotation, e.rotation)};
      worst_velocity = std::max(worst_velocity, (p.velocity_j - traj.State(t_j).velocity).norm());
    }
    EXPECT_LT(worst_velocity, 0.01);
    std::printf("prediction over %.3f s: worst %.4f mm, %.5f deg, velocity %.4f mm/s\n", span, 1e3 * worst.translation,
                worst.rotation, 1e3 * worst_velocity);
  }
}

TEST(ImuPrediction, KnownBiasesInTheStateAreRemoved) {
  synth::SynthOptions o = NoiseFreeImuOptions();
  o.gyro_bias = 2e-3;
  o.accel_bias = 2e-2;
  const synth::Trajectory traj(o);
  const std::vector<ImuSample> imu = ToSessionSamples(synth::SimulateImu(traj, o));
  const double t_i = 1.3, t_j = 2.3;
  ImuState state = GroundTruthState(traj, t_i);
  const Eigen::Isometry3d truth = Relative(traj, t_i, t_j);

  const ImuPrediction ignored = PredictWithImu(imu, true, t_i, t_j, state, Eigen::Isometry3d::Identity(),
                                               Eigen::Matrix3d::Identity());
  state.gyro_bias = synth::GyroBias(o);
  state.accel_bias = synth::AccelBias(o);
  const ImuPrediction removed = PredictWithImu(imu, true, t_i, t_j, state, Eigen::Isometry3d::Identity(),
                                               Eigen::Matrix3d::Identity());
  ASSERT_TRUE(ignored.ok && removed.ok);
  const PoseError e_ignored = Compare(ignored.T_i_j, truth), e_removed = Compare(removed.T_i_j, truth);
  EXPECT_GT(e_ignored.rotation, 0.1);  // the biases matter over 1 s ...
  EXPECT_GT(e_ignored.translation, 0.01);
  EXPECT_LT(e_removed.rotation, 0.01);  // ... and are gone when the state knows them
  EXPECT_LT(e_removed.translation, 0.001);
  bool ok = false;
  EXPECT_LT(RotationErrorDeg(IntegrateGyro(imu, t_i, t_j, state.gyro_bias, &ok), truth.linear()), 0.01);
  EXPECT_TRUE(ok);
}

TEST(ImuPrediction, WithoutGyroTheFallbackRotationIsUsed) {
  const synth::SynthOptions o = NoiseFreeImuOptions();
  const synth::Trajectory traj(o);
  std::vector<ImuSample> imu = ToSessionSamples(synth::SimulateImu(traj, o));
  for (ImuSample& s : imu) s.gyro.setZero();  // an accelerometer-only session
  const double t_i = 2.0, t_j = 2.0 + 1.0 / 30;
  const Eigen::Isometry3d truth = Relative(traj, t_i, t_j);
  const ImuPrediction p = PredictWithImu(imu, false, t_i, t_j, GroundTruthState(traj, t_i),
                                         Eigen::Isometry3d::Identity(), truth.linear());
  ASSERT_TRUE(p.ok);
  EXPECT_LT((p.T_i_j.linear() - truth.linear()).norm(), 1e-9);
  EXPECT_LT(Compare(p.T_i_j, truth).translation, 0.01);

  const Eigen::Matrix3d other = Eigen::AngleAxisd(0.1, Eigen::Vector3d::UnitY()).toRotationMatrix();
  const ImuPrediction q = PredictWithImu(imu, false, t_i, t_j, GroundTruthState(traj, t_i),
                                         Eigen::Isometry3d::Identity(), other);
  ASSERT_TRUE(q.ok);
  EXPECT_LT((q.T_i_j.linear() - other).norm(), 1e-9);
}

TEST(ImuPrediction, InsufficientCoverageIsNotOk) {
  const synth::SynthOptions o = NoiseFreeImuOptions();
  const synth::Trajectory traj(o);
  const std::vector<ImuSample> imu = ToSessionSamples(synth::SimulateImu(traj, o));
  const double last = imu.back().t;
  const ImuState state = GroundTruthState(traj, 1.0);
  const Eigen::Isometry3d I = Eigen::Isometry3d::Identity();
  EXPECT_FALSE(PredictWithImu(imu, true, last - 0.01, last + 0.01, state, I, I.linear()).ok);
  EXPECT_FALSE(PredictWithImu(imu, true, -0.01, 0.02, state, I, I.linear()).ok);
  EXPECT_FALSE(PredictWithImu({}, true, 0.0, 0.03, state, I, I.linear()).ok);
  EXPECT_FALSE(PredictWithImu(imu, true, 1.0, 0.9, state, I, I.linear()).ok);
  EXPECT_TRUE(PredictWithImu(imu, true, last - 0.01, last, state, I, I.linear()).ok);
  bool ok = true;
  const Eigen::Matrix3d R = IntegrateGyro(imu, last - 0.5, last + 0.5, Eigen::Vector3d::Zero(), &ok);
  EXPECT_FALSE(ok);
  EXPECT_TRUE(R.isIdentity());
}

// An IMU mounted away from the camera: rotated and offset. Its samples come from the camera
// trajectory: gyro = R_ci^T w_cam, accel = R_world_imu^T (a_imu - g) with the IMU origin's
// acceleration by central differences.
TEST(ImuPrediction, AccountsForTheExtrinsic) {
  const synth::SynthOptions o = NoiseFreeImuOptions();
  const synth::Trajectory traj(o);
  Eigen::Isometry3d cam_from_imu = Eigen::Isometry3d::Identity();
  cam_from_imu.linear() = (Eigen::AngleAxisd(kPi / 2, Eigen::Vector3d::UnitZ()) *
                           Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitX())).toRotationMatrix();
  cam_from_imu.translation() = Eigen::Vector3d(0.05, -0.03, 0.02);
  const auto imu_origin = [&](double t) { return Eigen::Vector3d(traj.WorldFromCam(t) * cam_from_imu.translation()); };
  std::vector<ImuSample> imu;
  constexpr double h = 1e-3;
  for (int k = 0; k <= 800; ++k) {
    const double t = 0.2 + k / 200.0;
    const synth::TrajectoryState st = traj.State(t);
    const Eigen::Matrix3d R_w_imu = st.world_from_cam.linear() * cam_from_imu.linear();
    const Eigen::Vector3d a = (imu_origin(t + h) - 2 * imu_origin(t) + imu_origin(t - h)) / (h * h);
    imu.push_back({t, cam_from_imu.linear().transpose() * st.angular_velocity,
                   R_w_imu.transpose() * (a - synth::GravityWorld())});
  }
  for (double span : {1.0 / 30, 0.5}) {
    const double t_i = 1.05, t_j = t_i + span;
    const ImuPrediction p = PredictWithImu(imu, true, t_i, t_j, GroundTruthState(traj, t_i), cam_from_imu,
                                           Eigen::Matrix3d::Identity());
    ASSERT_TRUE(p.ok);
    const PoseError e = Compare(p.T_i_j, Relative(traj, t_i, t_j));
    EXPECT_LT(e.translation, 0.001) << span;
    EXPECT_LT(e.rotation, 0.01) << span;
    EXPECT_LT((p.velocity_j - traj.State(t_j).velocity).norm(), 0.002) << span;
  }
}

TEST(ImuPrediction, GravityInCameraFromAStaticStretch) {
  // A still, tilted IMU with a rotated mount: the specific force is -g in the IMU frame.
  Eigen::Isometry3d cam_from_imu = Eigen::Isometry3d::Identity();
  cam_from_imu.linear() = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  const Eigen::Matrix3d R_w_cam = Eigen::AngleAxisd(2.0, Eigen::Vector3d(-1, 0.5, 0.2).normalized()).toRotationMatrix();
  const Eigen::Matrix3d R_w_imu = R_w_cam * cam_from_imu.linear();
  const Eigen::Vector3d g(0, 0, -9.81);
  std::vector<ImuSample> imu;
  for (int k = 0; k < 200; ++k) {
    // Accelerometer noise that averages out over the window.
    const double wobble = 0.05 * std::sin(0.37 * k);
    imu.push_back({0.005 * k, Eigen::Vector3d::Zero(), R_w_imu.transpose() * -g + Eigen::Vector3d::Constant(wobble)});
  }
  const Eigen::Vector3d g_cam = EstimateGravityInCamera(imu, 0.0, 0.99, cam_from_imu);
  const Eigen::Vector3d truth = R_w_cam.transpose() * g;
  EXPECT_LT(std::acos(std::min(1.0, g_cam.normalized().dot(truth.normalized()))) * 180 / kPi, 1.0);
  EXPECT_NEAR(g_cam.norm(), 9.81, 0.05);
  EXPECT_TRUE(EstimateGravityInCamera(imu, 5.0, 1.0, cam_from_imu).isZero());  // no samples there
}

TEST(ImuPrediction, GravityInCameraWhileWalkingIsGravityLessTheMeanAcceleration) {
  // Walking round the loop accelerates the camera (centripetally, ~0.3 m/s^2 at this pace), which no
  // window averages away: the estimate is R_cam0_world (g - mean a), the rotation during the window
  // undone by the gyro. Checked against that, and its angle to true gravity reported.
  const synth::SynthOptions o = NoiseFreeImuOptions();
  const synth::Trajectory traj(o);
  const std::vector<ImuSample> imu = ToSessionSamples(synth::SimulateImu(traj, o));
  const auto angle_deg = [](const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
    return std::acos(std::min(1.0, a.normalized().dot(b.normalized()))) * 180 / kPi;
  };
  double worst_model = 0, worst_gravity = 0;
  for (double t0 : {0.0, 1.0, 2.5}) {
    const Eigen::Vector3d g_cam = EstimateGravityInCamera(imu, t0, 1.0, Eigen::Isometry3d::Identity());
    Eigen::Vector3d mean_accel = Eigen::Vector3d::Zero();
    constexpr int kSteps = 2000;
    for (int k = 0; k < kSteps; ++k) mean_accel += traj.State(t0 + (k + 0.5) / kSteps).acceleration / kSteps;
    const Eigen::Matrix3d R_c0_w = traj.WorldFromCam(t0).linear().transpose();
    const Eigen::Vector3d expected = R_c0_w * (synth::GravityWorld() - mean_accel);
    EXPECT_LT((g_cam - expected).norm(), 1e-3) << "t0 " << t0;
    worst_model = std::max(worst_model, angle_deg(g_cam, expected));
    worst_gravity = std::max(worst_gravity, angle_deg(g_cam, R_c0_w * synth::GravityWorld()));
  }
  std::printf("gravity from 1 s of walking: %.4f deg from g - mean(a), %.2f deg from g\n", worst_model,
              worst_gravity);
}

}  // namespace
}  // namespace recon
