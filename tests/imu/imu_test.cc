// Tests of the IMU filter, preintegration (Forster T-RO 2017), relative pose and calibration against
// the synthetic trajectory, whose IMU samples are exact with noise and biases off (pipeline/synth:
// world z up, gravity (0, 0, -9.81), IMU frame = camera frame).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "pipeline/synth/synth.h"
#include "stages/imu/imu_calibration.h"
#include "stages/imu/imu_filter.h"
#include "stages/imu/preintegration.h"
#include "tests/support/synth_imu.h"

namespace recon {
namespace {

using test::RotationErrorDeg;
using test::ToSessionSamples;

using test::NoiseFreeImuOptions;

constexpr double kPi = 3.14159265358979323846;
using Vector9d = Eigen::Matrix<double, 9, 1>;
using Vector6d = Eigen::Matrix<double, 6, 1>;

Eigen::Vector3d Log(const Eigen::Matrix3d& R) {
  const Eigen::AngleAxisd aa(R);
  return aa.angle() * aa.axis();
}

// A rotated, offset IMU mount.
Eigen::Isometry3d Mount() {
  Eigen::Isometry3d cam_from_imu = Eigen::Isometry3d::Identity();
  cam_from_imu.linear() = (Eigen::AngleAxisd(kPi / 2, Eigen::Vector3d::UnitZ()) *
                           Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitX())).toRotationMatrix();
  cam_from_imu.translation() = Eigen::Vector3d(0.05, -0.03, 0.02);
  return cam_from_imu;
}

// Exact samples of an IMU at cam_from_imu on the camera trajectory, 200 Hz over [t0, t1]: gyro =
// R_ci^T w_cam, accel = R_world_imu^T (a_imu - g), the IMU origin's acceleration by central differences.
std::vector<ImuSample> MountedImu(const synth::Trajectory& traj, const Eigen::Isometry3d& cam_from_imu, double t0,
                                  double t1) {
  const auto origin = [&](double t) { return Eigen::Vector3d(traj.WorldFromCam(t) * cam_from_imu.translation()); };
  std::vector<ImuSample> imu;
  constexpr double h = 1e-3;
  for (int k = 0; t0 + k / 200.0 <= t1 + 1e-9; ++k) {
    const double t = t0 + k / 200.0;
    const synth::TrajectoryState st = traj.State(t);
    const Eigen::Matrix3d R_w_imu = st.world_from_cam.linear() * cam_from_imu.linear();
    const Eigen::Vector3d a = (origin(t + h) - 2 * origin(t) + origin(t - h)) / (h * h);
    imu.push_back({t, cam_from_imu.linear().transpose() * st.angular_velocity,
                   R_w_imu.transpose() * (a - synth::GravityWorld())});
  }
  return imu;
}

ImuNoise Noise(double gyro, double accel) {
  ImuNoise n;
  n.gyro_density = gyro;
  n.accel_density = accel;
  return n;
}

ImuDelta Preintegrate(const std::vector<ImuSample>& imu, double t0, double t1, const ImuNoise& noise = ImuNoise()) {
  Preintegration p(Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero(), noise);
  EXPECT_TRUE(p.Integrate(imu, t0, t1));
  return p.Delta();
}

TEST(ImuFilter, RemovesNoiseWithoutDelayingAStep) {
  std::mt19937 rng(7);
  std::normal_distribution<double> normal(0, 0.1);
  std::vector<ImuSample> step, noise;
  for (int k = 0; k < 800; ++k) {  // 4 s at 200 Hz, the step between samples 399 and 400
    const double t = k / 200.0;
    step.push_back({t, Eigen::Vector3d::Constant(k >= 400 ? 1.0 : 0.0), Eigen::Vector3d::Constant(9.81)});
    noise.push_back({t, Eigen::Vector3d(normal(rng), normal(rng), normal(rng)), Eigen::Vector3d::Zero()});
  }
  ImuFilterOptions o;  // 20 Hz
  const std::vector<ImuSample> fs = FilterImu(step, o), fn = FilterImu(noise, o);
  // Zero phase: the 50% crossing stays midway between samples 399 and 400.
  int k = 0;
  while (fs[static_cast<size_t>(k + 1)].gyro.x() < 0.5) ++k;
  const double a = fs[static_cast<size_t>(k)].gyro.x(), b = fs[static_cast<size_t>(k + 1)].gyro.x();
  const double crossing = (k + (0.5 - a) / (b - a)) / 200.0;
  EXPECT_NEAR(crossing, 399.5 / 200.0, 1e-4);
  EXPECT_NEAR(fs[100].gyro.x(), 0.0, 1e-6);  // unit DC gain, no end transient
  EXPECT_NEAR(fs[700].gyro.x(), 1.0, 1e-6);
  EXPECT_NEAR(fs.front().accel.z(), 9.81, 1e-9);
  EXPECT_NEAR(fs.back().accel.z(), 9.81, 1e-9);
  double in = 0, out = 0;
  for (size_t i = 0; i < noise.size(); ++i) in += noise[i].gyro.squaredNorm(), out += fn[i].gyro.squaredNorm();
  EXPECT_LT(out / in, 0.35);  // a 20 Hz cutoff keeps ~1/5 of white noise up to 100 Hz
  std::printf("filter: 50%% crossing at %+.3f ms from the step, noise variance ratio %.3f\n",
              1e3 * (crossing - 399.5 / 200.0), out / in);

  o.cutoff_hz = 0;
  o.time_offset = 0.25;
  const std::vector<ImuSample> shifted = FilterImu(noise, o);
  EXPECT_DOUBLE_EQ(shifted[10].t, noise[10].t + 0.25);
  EXPECT_EQ(shifted[10].gyro, noise[10].gyro);
  o.cutoff_hz = -1;
  EXPECT_THROW(o.Check(), OptionError);
}

TEST(Preintegration, MatchesGroundTruthRotationAndPosition) {
  const synth::SynthOptions o = NoiseFreeImuOptions();
  const synth::Trajectory traj(o);
  const std::vector<ImuSample> imu = ToSessionSamples(synth::SimulateImu(traj, o));
  const Eigen::Vector3d g = synth::GravityWorld();
  double worst_rot = 0, worst_pos = 0, worst_vel = 0;
  for (double t0 : {0.0, 1.0123, 2.4567, 3.5}) {
    const ImuDelta r = Preintegrate(imu, t0, t0 + 1.0);
    const Eigen::Matrix3d R_true = traj.WorldFromCam(t0).linear().transpose() * traj.WorldFromCam(t0 + 1).linear();
    worst_rot = std::max(worst_rot, RotationErrorDeg(r.dR, R_true));
    const double t1 = t0 + 0.5;
    const ImuDelta d = Preintegrate(imu, t0, t1);
    const synth::TrajectoryState si = traj.State(t0), sj = traj.State(t1);
    const Eigen::Matrix3d& Ri = si.world_from_cam.linear();
    const Eigen::Vector3d p = si.world_from_cam.translation() + si.velocity * d.dt + 0.5 * g * d.dt * d.dt + Ri * d.dp;
    worst_pos = std::max(worst_pos, (p - sj.world_from_cam.translation()).norm());
    worst_vel = std::max(worst_vel, (si.velocity + g * d.dt + Ri * d.dv - sj.velocity).norm());
  }
  EXPECT_LT(worst_rot, 0.1);
  EXPECT_LT(worst_pos, 0.01);
  EXPECT_LT(worst_vel, 0.01);
  std::printf("preintegration: rotation over 1 s %.5f deg, position over 0.5 s %.4f mm, velocity %.4f mm/s\n",
              worst_rot, 1e3 * worst_pos, 1e3 * worst_vel);
}

TEST(Preintegration, BiasUpdateAndCoverage) {
  synth::SynthOptions o = NoiseFreeImuOptions();
  o.gyro_bias = 2e-3;
  o.accel_bias = 2e-2;
  const synth::Trajectory traj(o);
  const std::vector<ImuSample> imu = ToSessionSamples(synth::SimulateImu(traj, o));
  Preintegration p(Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero(), ImuNoise());
  ASSERT_TRUE(p.Integrate(imu, 1.0, 1.4));
  ASSERT_TRUE(p.Integrate(imu, 1.4, 2.0));  // appended
  EXPECT_FALSE(p.Integrate(imu, 2.1, 2.2));  // does not continue
  const ImuDelta fixed = p.Corrected(synth::GyroBias(o), synth::AccelBias(o));
  Preintegration exact(synth::GyroBias(o), synth::AccelBias(o), ImuNoise());
  ASSERT_TRUE(exact.Integrate(imu, 1.0, 2.0));
  EXPECT_GT(RotationErrorDeg(p.Delta().dR, exact.Delta().dR), 0.1);  // the bias matters ...
  EXPECT_LT(RotationErrorDeg(fixed.dR, exact.Delta().dR), 1e-3);      // ... and eq. 44 removes it, to first order
  // (the rest is second order: ~ 1/2 |b_g t|^2 |f| ~ 1e-4 m/s with |f| ~ g)
  EXPECT_LT((fixed.dv - exact.Delta().dv).norm(), 0.01 * (p.Delta().dv - exact.Delta().dv).norm());
  EXPECT_LT((fixed.dp - exact.Delta().dp).norm(), 0.01 * (p.Delta().dp - exact.Delta().dp).norm());
  Preintegration q(Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero(), ImuNoise());
  EXPECT_FALSE(q.Integrate(imu, imu.back().t - 0.1, imu.back().t + 0.1));
  EXPECT_FALSE(q.Integrate({}, 0.0, 0.1));
  EXPECT_FALSE(q.Integrate(imu, 1.0, 0.9));
}

TEST(Preintegration, CovarianceGrowsWithTime) {
  const synth::SynthOptions o = NoiseFreeImuOptions();
  const synth::Trajectory traj(o);
  const std::vector<ImuSample> imu = ToSessionSamples(synth::SimulateImu(traj, o));
  Preintegration p(Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero(), ImuNoise());
  Eigen::Vector3d last = Eigen::Vector3d::Zero();
  for (int k = 1; k <= 20; ++k) {
    ASSERT_TRUE(p.Integrate(imu, 1.0 + 0.1 * (k - 1), 1.0 + 0.1 * k));
    const Matrix9d& c = p.Delta().covariance;
    const Eigen::Vector3d traces(c.block<3, 3>(0, 0).trace(), c.block<3, 3>(3, 3).trace(), c.block<3, 3>(6, 6).trace());
    EXPECT_TRUE((traces.array() > last.array()).all()) << "step " << k;
    last = traces;
  }
}

// Monte Carlo over white noise: the spread of the increments against Forster's covariance.
TEST(Preintegration, CovarianceMatchesMonteCarlo) {
  const synth::SynthOptions o = NoiseFreeImuOptions();
  const synth::Trajectory traj(o);
  const std::vector<ImuSample> clean = ToSessionSamples(synth::SimulateImu(traj, o));
  const ImuNoise noise = Noise(1e-3, 1e-2);
  const double t0 = 1.0, t1 = 2.0;
  const ImuDelta ref = Preintegrate(clean, t0, t1, noise);
  std::mt19937 rng(11);
  std::normal_distribution<double> normal(0, 1);
  const double sg = noise.gyro_density * std::sqrt(o.imu_rate), sa = noise.accel_density * std::sqrt(o.imu_rate);
  Matrix9d mc = Matrix9d::Zero();
  double mahalanobis = 0;
  const int runs = 400;
  for (int r = 0; r < runs; ++r) {
    std::vector<ImuSample> noisy = clean;
    for (ImuSample& s : noisy) {
      s.gyro += sg * Eigen::Vector3d(normal(rng), normal(rng), normal(rng));
      s.accel += sa * Eigen::Vector3d(normal(rng), normal(rng), normal(rng));
    }
    const ImuDelta d = Preintegrate(noisy, t0, t1, noise);
    Vector9d e;
    e << Log(ref.dR.transpose() * d.dR), d.dv - ref.dv, d.dp - ref.dp;
    mc += e * e.transpose() / runs;
    mahalanobis += e.dot(ref.covariance.ldlt().solve(e)) / runs;
  }
  for (int b = 0; b < 3; ++b) {
    const double ratio = mc.block<3, 3>(3 * b, 3 * b).trace() / ref.covariance.block<3, 3>(3 * b, 3 * b).trace();
    EXPECT_GT(ratio, 0.5) << "block " << b;
    EXPECT_LT(ratio, 2.0) << "block " << b;
    std::printf("Monte Carlo / predicted variance, %s: %.3f\n", b == 0 ? "dphi" : b == 1 ? "dv" : "dp", ratio);
  }
  EXPECT_GT(mahalanobis, 9 / 2.0);
  EXPECT_LT(mahalanobis, 9 * 2.0);
  std::printf("mean squared Mahalanobis distance %.2f (9 expected)\n", mahalanobis);
}

TEST(ImuRelativePose, MatchesGroundTruthWithAMountedImu) {
  const synth::SynthOptions o = NoiseFreeImuOptions();
  const synth::Trajectory traj(o);
  for (const Eigen::Isometry3d& mount : {Eigen::Isometry3d(Eigen::Isometry3d::Identity()), Mount()}) {
    const std::vector<ImuSample> imu = MountedImu(traj, mount, 0.5, 3.0);
    for (double span : {1.0 / 30, 0.5}) {
      const double t_i = 1.05, t_j = t_i + span;
      const synth::TrajectoryState si = traj.State(t_i);
      const ImuRelative r = RelativePoseFromImu(Preintegrate(imu, t_i, t_j), si.world_from_cam, si.velocity,
                                                synth::GravityWorld(), mount, Eigen::Matrix3d::Identity() * 1e-4);
      ASSERT_TRUE(r.ok);
      const Eigen::Isometry3d truth = traj.WorldFromCam(t_i).inverse() * traj.WorldFromCam(t_j);
      EXPECT_LT((r.T_i_j.translation() - truth.translation()).norm(), 0.001) << span;
      EXPECT_LT(RotationErrorDeg(r.T_i_j.linear(), truth.linear()), 0.01) << span;
      EXPECT_LT((r.velocity_j - traj.State(t_j).velocity).norm(), 0.002) << span;
      EXPECT_GT(r.information.determinant(), 0);
    }
  }
  EXPECT_FALSE(RelativePoseFromImu(ImuDelta(), Eigen::Isometry3d::Identity(), Eigen::Vector3d::Zero(),
                                   synth::GravityWorld(), Eigen::Isometry3d::Identity(), Eigen::Matrix3d::Zero())
                   .ok);
}

// Monte Carlo over IMU noise, bias and initial velocity with a mounted IMU: the camera-frame spread
// of T_i_j against the information (tests the velocity term, the bias term and the adjoint).
TEST(ImuRelativePose, InformationMatchesMonteCarlo) {
  const synth::SynthOptions o = NoiseFreeImuOptions();
  const synth::Trajectory traj(o);
  const Eigen::Isometry3d mount = Mount();
  const std::vector<ImuSample> clean = MountedImu(traj, mount, 0.5, 2.5);
  const ImuNoise noise = Noise(1e-3, 1e-2);
  const double t_i = 1.0, t_j = 2.0, sv = 0.02, sbg = 1e-3, sba = 1e-2;
  const synth::TrajectoryState si = traj.State(t_i);
  const Eigen::Isometry3d truth = traj.WorldFromCam(t_i).inverse() * traj.WorldFromCam(t_j);
  Matrix6d bias_cov = Matrix6d::Identity() * sbg * sbg;
  bias_cov.bottomRightCorner<3, 3>() = Eigen::Matrix3d::Identity() * sba * sba;
  const ImuRelative ref = RelativePoseFromImu(Preintegrate(clean, t_i, t_j, noise), si.world_from_cam, si.velocity,
                                              synth::GravityWorld(), mount, Eigen::Matrix3d::Identity() * sv * sv,
                                              bias_cov);
  const Matrix6d predicted = ref.information.inverse();
  std::mt19937 rng(5);
  std::normal_distribution<double> normal(0, 1);
  const auto draw = [&](double s) { return Eigen::Vector3d(s * normal(rng), s * normal(rng), s * normal(rng)); };
  const double sg = noise.gyro_density * std::sqrt(200.0), sa = noise.accel_density * std::sqrt(200.0);
  Matrix6d mc = Matrix6d::Zero();
  double mahalanobis = 0;
  const int runs = 400;
  for (int r = 0; r < runs; ++r) {
    std::vector<ImuSample> noisy = clean;
    const Eigen::Vector3d bg = draw(sbg), ba = draw(sba);
    for (ImuSample& s : noisy) {
      s.gyro += bg + draw(sg);
      s.accel += ba + draw(sa);
    }
    const ImuRelative e = RelativePoseFromImu(Preintegrate(noisy, t_i, t_j, noise), si.world_from_cam,
                                              si.velocity + draw(sv), synth::GravityWorld(), mount,
                                              Eigen::Matrix3d::Identity());
    Vector6d xi;  // T_est = T_true Exp(xi), first order
    xi << truth.linear().transpose() * (e.T_i_j.translation() - truth.translation()),
        Log(truth.linear().transpose() * e.T_i_j.linear());
    mc += xi * xi.transpose() / runs;
    mahalanobis += xi.dot(ref.information * xi) / runs;
  }
  for (int k = 0; k < 6; ++k) {
    EXPECT_GT(mc(k, k) / predicted(k, k), 0.5) << "axis " << k;
    EXPECT_LT(mc(k, k) / predicted(k, k), 2.0) << "axis " << k;
  }
  EXPECT_GT(mahalanobis, 3.0);
  EXPECT_LT(mahalanobis, 12.0);
  std::printf("relative pose: MC / predicted variance rho %.2f %.2f %.2f phi %.2f %.2f %.2f; Mahalanobis %.2f (6)\n",
              mc(0, 0) / predicted(0, 0), mc(1, 1) / predicted(1, 1), mc(2, 2) / predicted(2, 2),
              mc(3, 3) / predicted(3, 3), mc(4, 4) / predicted(4, 4), mc(5, 5) / predicted(5, 5), mahalanobis);
}

TEST(ImuGravity, DirectionFromTheAccelerometerAndRollPitchCheck) {
  // A still, tilted, mounted IMU with white noise: the specific force is -g in the IMU frame.
  const Eigen::Isometry3d mount = Mount();
  const Eigen::Matrix3d R_w_cam = Eigen::AngleAxisd(0.8, Eigen::Vector3d(1, -2, 0.5).normalized()).toRotationMatrix();
  const Eigen::Matrix3d R_w_imu = R_w_cam * mount.linear();
  std::mt19937 rng(3);
  std::normal_distribution<double> normal(0, 0.05);
  std::vector<ImuSample> imu;
  for (int k = 0; k < 200; ++k)
    imu.push_back({k / 200.0, Eigen::Vector3d::Zero(),
                   Eigen::Vector3d(-R_w_imu.transpose() * synth::GravityWorld()) +
                       Eigen::Vector3d(normal(rng), normal(rng), normal(rng))});
  const Eigen::Vector3d truth = R_w_cam.transpose() * synth::GravityWorld().normalized();
  for (bool has_gyro : {false, true}) {
    const GravityDirection g = GravityDirectionInCamera(imu, 0.5, 0.5, mount, has_gyro);
    ASSERT_TRUE(g.ok);
    EXPECT_LT(std::acos(std::min(1.0, g.direction.dot(truth))) * 180 / kPi, 0.2);
    EXPECT_NEAR(g.magnitude, 9.81, 0.05);
  }
  EXPECT_FALSE(GravityDirectionInCamera(imu, 5.0, 0.2, mount, false).ok);

  // On the moving synthetic camera, with the gyro: within the tilt the loop's mean acceleration causes.
  const synth::SynthOptions o = NoiseFreeImuOptions();
  const synth::Trajectory traj(o);
  const std::vector<ImuSample> moving = ToSessionSamples(synth::SimulateImu(traj, o));
  const Eigen::Isometry3d I = Eigen::Isometry3d::Identity();
  for (double t : {1.0, 2.5, 4.0}) {
    const GravityDirection g = GravityDirectionInCamera(moving, t, 1.0, I, true);
    const Eigen::Vector3d g_true = traj.WorldFromCam(t).linear().transpose() * synth::GravityWorld().normalized();
    EXPECT_LT(std::acos(std::min(1.0, g.direction.dot(g_true))) * 180 / kPi, 4.0) << t;
  }
  const Eigen::Vector3d gi = traj.WorldFromCam(1.0).linear().transpose() * synth::GravityWorld();
  const Eigen::Vector3d gj = traj.WorldFromCam(1.5).linear().transpose() * synth::GravityWorld();
  Eigen::Isometry3d T = traj.WorldFromCam(1.0).inverse() * traj.WorldFromCam(1.5);
  EXPECT_LT(GravityDisagreementDeg(T, gi, gj), 1e-6);
  T.linear() = Eigen::AngleAxisd(3 * kPi / 180, gi.unitOrthogonal()).toRotationMatrix() * T.linear();
  EXPECT_NEAR(GravityDisagreementDeg(T, gi, gj), 3.0, 1e-6);
}

// VO = the ground-truth poses at the frame times, every pair reliable.
ImuCalibrationInput GroundTruthVo(const synth::SynthOptions& o, const synth::Trajectory& traj) {
  ImuCalibrationInput in;
  in.imu = ToSessionSamples(synth::SimulateImu(traj, o));
  for (int i = 0; i < o.frames; ++i) in.poses.push_back({i / o.fps, traj.WorldFromCam(i / o.fps)});
  in.reliable.assign(in.poses.size() - 1, true);
  return in;
}

double GravityErrorDeg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::atan2(a.cross(b).norm(), a.dot(b)) * 180 / kPi;
}

TEST(ImuCalibration, RecoversGyroBiasGravityAndVelocities) {
  synth::SynthOptions o = NoiseFreeImuOptions(300);  // 10 s: four windows
  o.gyro_noise = 2e-4;
  o.accel_noise = 2e-3;
  o.gyro_bias = 3e-3;
  o.accel_bias = 2e-2;  // not estimated: costs ~0.1 deg of gravity
  const synth::Trajectory traj(o);
  ImuCalibrationInput in = GroundTruthVo(o, traj);
  const Eigen::Vector3d bg = synth::GyroBias(o);
  for (bool rotated_world : {false, true}) {
    // rotated_world: VO's world is the first camera's frame, so gravity is R_w0^T g there.
    const Eigen::Isometry3d vo_from_world =
        rotated_world ? in.poses[0].world_from_cam.inverse() : Eigen::Isometry3d::Identity();
    const Eigen::Matrix3d R_vo_w = vo_from_world.linear();
    ImuCalibrationInput vo = in;
    for (StampedPose& p : vo.poses) p.world_from_cam = vo_from_world * p.world_from_cam;
    const ImuCalibrationTrack track = CalibrateImu(vo, ImuCalibrationOptions());
    ASSERT_EQ(track.windows.size(), 4u);
    double worst_bias = 0, worst_gravity = 0, worst_velocity = 0;
    for (const ImuCalibration& c : track.windows) {
      ASSERT_TRUE(c.gyro_ok && c.gravity_ok) << c.reason;
      worst_bias = std::max(worst_bias, (c.gyro_bias - bg).norm() / bg.norm());
      worst_gravity = std::max(worst_gravity, GravityErrorDeg(c.gravity_world, R_vo_w * synth::GravityWorld()));
      for (const StampedVelocity& v : c.velocities)
        worst_velocity = std::max(worst_velocity, (v.velocity - R_vo_w * traj.State(v.t).velocity).norm());
    }
    EXPECT_LT(worst_bias, 0.1);
    EXPECT_LT(worst_gravity, 1.0);
    EXPECT_LT(worst_velocity, 0.05);  // the unestimated accel bias (0.035 m/s^2) over the window: ~2 cm/s
    std::printf("calibration%s: gyro bias error %.1f%% of %.2e rad/s, gravity %.3f deg, velocity %.1f mm/s\n",
                rotated_world ? " (rotated VO world)" : "", 100 * worst_bias, bg.norm(), worst_gravity,
                1e3 * worst_velocity);
  }
}

// VO with a little noise per pose (0.01 deg, 1 mm): the bias within 15%, gravity within 1 deg.
TEST(ImuCalibration, NoisyVo) {
  synth::SynthOptions o = NoiseFreeImuOptions(300);
  o.gyro_noise = 2e-4;
  o.accel_noise = 2e-3;
  o.gyro_bias = 3e-3;
  const synth::Trajectory traj(o);
  ImuCalibrationInput in = GroundTruthVo(o, traj);
  std::mt19937 rng(9);
  std::normal_distribution<double> normal(0, 1);
  const double sr = 0.01 * kPi / 180, sp = 0.001;
  for (StampedPose& p : in.poses) {
    const Eigen::Vector3d phi = sr * Eigen::Vector3d(normal(rng), normal(rng), normal(rng));
    p.world_from_cam.rotate(Eigen::AngleAxisd(phi.norm(), phi.normalized()));
    p.world_from_cam.pretranslate(sp * Eigen::Vector3d(normal(rng), normal(rng), normal(rng)));
  }
  ImuCalibrationOptions opt;
  opt.vo_rotation_sigma_deg = 0.01;
  opt.vo_position_sigma = sp;
  const Eigen::Vector3d bg = synth::GyroBias(o);
  double worst_bias = 0, worst_gravity = 0;
  for (const ImuCalibration& c : CalibrateImu(in, opt).windows) {
    ASSERT_TRUE(c.gyro_ok && c.gravity_ok) << c.reason;
    worst_bias = std::max(worst_bias, (c.gyro_bias - bg).norm() / bg.norm());
    worst_gravity = std::max(worst_gravity, GravityErrorDeg(c.gravity_world, synth::GravityWorld()));
  }
  EXPECT_LT(worst_bias, 0.15);
  EXPECT_LT(worst_gravity, 1.0);
  std::printf("calibration, noisy VO: gyro bias error %.1f%%, gravity %.3f deg\n", 100 * worst_bias, worst_gravity);
}

TEST(ImuCalibration, MountedImuAndAccelerometerOnly) {
  const synth::SynthOptions o = NoiseFreeImuOptions(150);
  const synth::Trajectory traj(o);
  ImuCalibrationInput in = GroundTruthVo(o, traj);
  in.cam_from_imu = Mount();
  in.imu = MountedImu(traj, in.cam_from_imu, 0.0, traj.Duration());
  const Eigen::Vector3d bg(2e-3, -3e-3, 1e-3);  // IMU frame
  for (ImuSample& s : in.imu) s.gyro += bg;
  ImuCalibrationOptions opt;
  opt.window = 5;
  const ImuCalibration c = CalibrateImu(in, opt).CalibrationAt(2.0);
  ASSERT_TRUE(c.gyro_ok && c.gravity_ok) << c.reason;
  EXPECT_LT((c.gyro_bias - bg).norm(), 0.02 * bg.norm());
  EXPECT_LT(GravityErrorDeg(c.gravity_world, synth::GravityWorld()), 0.1);

  for (ImuSample& s : in.imu) s.gyro.setZero();  // accelerometer only: rotations from VO
  in.has_gyro = false;
  const ImuCalibration a = CalibrateImu(in, opt).CalibrationAt(2.0);
  EXPECT_FALSE(a.gyro_ok);
  ASSERT_TRUE(a.gravity_ok) << a.reason;
  EXPECT_LT(GravityErrorDeg(a.gravity_world, synth::GravityWorld()), 1.0);
  std::printf("mounted IMU: bias error %.2e rad/s, gravity %.4f deg; accelerometer only: gravity %.5f deg\n",
              (c.gyro_bias - bg).norm(), GravityErrorDeg(c.gravity_world, synth::GravityWorld()),
              GravityErrorDeg(a.gravity_world, synth::GravityWorld()));
}

TEST(ImuCalibration, UnreliableWindowBorrowsFromItsNeighbour) {
  synth::SynthOptions o = NoiseFreeImuOptions(300);
  o.gyro_bias = 3e-3;
  const synth::Trajectory traj(o);
  ImuCalibrationInput in = GroundTruthVo(o, traj);
  // VO lost from 2.5 s to 5 s, and it comes back with a jump (the later poses offset by 0.3 m).
  for (size_t k = 0; k + 1 < in.poses.size(); ++k) {
    if (in.poses[k].t >= 2.5 && in.poses[k].t < 5.0) in.reliable[k] = false;
    if (in.poses[k].t >= 4.0) in.poses[k].world_from_cam.pretranslate(Eigen::Vector3d(0.3, 0, 0));
  }
  const ImuCalibrationTrack track = CalibrateImu(in, ImuCalibrationOptions());
  ASSERT_EQ(track.windows.size(), 4u);
  EXPECT_FALSE(track.windows[1].gyro_ok || track.windows[1].gravity_ok);
  EXPECT_NE(track.windows[1].reason.find("min_pairs"), std::string::npos);
  const ImuCalibration c = track.CalibrationAt(3.0);
  EXPECT_TRUE(c.gyro_ok && c.gravity_ok);
  EXPECT_NE(c.reason.find("from the window"), std::string::npos) << c.reason;
  EXPECT_LT((c.gyro_bias - synth::GyroBias(o)).norm(), 0.05 * synth::GyroBias(o).norm());
  EXPECT_TRUE(track.windows[2].gyro_ok && track.windows[2].gravity_ok) << track.windows[2].reason;
  in.reliable.pop_back();
  EXPECT_THROW(CalibrateImu(in, ImuCalibrationOptions()), std::invalid_argument);
}

}  // namespace
}  // namespace recon
