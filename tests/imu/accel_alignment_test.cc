// The accelerometer's rotation into the camera and its time offset, estimated from vision
// (stages/imu/accel_alignment.h), on the synthetic trajectory with the generator's accelerometer
// (noise and bias on) mounted and stamped as a real one may be, against vision poses with noise.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "pipeline/synth/synth.h"
#include "stages/imu/accel_alignment.h"
#include "tests/support/synth_imu.h"

namespace recon::test {
namespace {

struct Case {
  synth::SynthOptions options;
  std::vector<ImuSample> accel;     // accelerometer only, as a TUM accelerometer.txt gives it
  std::vector<VisionPose> vision;   // 30 Hz, 1 mm and 0.05 deg of noise per frame
};

Case MakeCase(int frames, double mount_deg, double time_offset, double sway_deg = 0) {
  Case c;
  c.options.frames = frames;
  c.options.imu_mount_deg = mount_deg;
  c.options.imu_time_offset = time_offset;
  c.options.sway_deg = sway_deg;
  const synth::Trajectory traj(c.options);
  for (const ImuSample& s : ToSessionSamples(synth::SimulateImu(traj, c.options))) c.accel.push_back({s.t, {0, 0, 0}, s.accel});
  std::mt19937 rng(7);
  std::normal_distribution<double> n(0, 1);
  for (int i = 0; i < frames; ++i) {
    const double t = i / c.options.fps;
    Eigen::Isometry3d T = traj.WorldFromCam(t);
    const Eigen::Vector3d w(n(rng), n(rng), n(rng));
    T.linear() = T.linear() * Eigen::AngleAxisd(0.05 * M_PI / 180 * w.norm(), w.normalized()).toRotationMatrix();
    T.translation() += 0.001 * Eigen::Vector3d(n(rng), n(rng), n(rng));
    c.vision.push_back({t, T});
  }
  return c;
}

AccelAlignmentOptions Defaults() { return AccelAlignmentOptions(); }

// How far the estimated gravity direction in the camera is from the true one, median over the frames
// (the part of the rotation that matters to a gravity edge).
double GravityErrorDeg(const Case& c, const AccelAlignment& a) {
  const synth::Trajectory traj(c.options);
  const Eigen::Matrix3d truth = c.options.CamFromImuRotation();
  std::vector<double> e;
  for (const VisionPose& f : c.vision) {
    const Eigen::Vector3d g_cam = traj.WorldFromCam(f.t).linear().transpose() * synth::GravityWorld().normalized();
    const Eigen::Vector3d est = a.cam_from_accel * truth.transpose() * g_cam;
    e.push_back(std::atan2(est.cross(g_cam).norm(), est.dot(g_cam)) * 180 / M_PI);
  }
  std::nth_element(e.begin(), e.begin() + static_cast<long>(e.size() / 2), e.end());
  return e[e.size() / 2];
}

TEST(AccelAlignmentTest, FindsAMisMountedLateAccelerometer) {
  const Case c = MakeCase(300, 20, 0.05);
  const AccelAlignment a = AlignAccelerometer(c.accel, false, c.vision, Eigen::Matrix3d::Identity(), Defaults());
  ASSERT_TRUE(a.ok) << a.reason;
  EXPECT_TRUE(a.estimated) << "F " << a.f_statistic;
  EXPECT_NEAR(a.time_offset, 0.05, 0.02);
  EXPECT_LT(GravityErrorDeg(c, a), 1.0);
  EXPECT_NEAR(a.prior_error_deg, 20, 5);
  EXPECT_GT(a.quasi_static, 20);
  std::printf("mount 20 deg, 50 ms late: tau %.3f s, declared error %.2f deg, gravity error %.2f deg, sigma %.2f "
              "(raw %.2f) deg, %d of %d windows, F %.0f\n",
              a.time_offset, a.prior_error_deg, GravityErrorDeg(c, a), a.sigma_deg, a.raw_sigma_deg, a.quasi_static,
              a.windows, a.f_statistic);
}

TEST(AccelAlignmentTest, FindsAnAccelerometerTurnedByNinetyDegrees) {
  const Case c = MakeCase(300, 90, -0.03);
  const AccelAlignment a = AlignAccelerometer(c.accel, false, c.vision, Eigen::Matrix3d::Identity(), Defaults());
  ASSERT_TRUE(a.ok) << a.reason;
  EXPECT_TRUE(a.estimated);
  // Quasi-static windows tilt by at most 15 deg/s, so a 20 ms offset moves their gravity by at most
  // 0.3 deg: the offset is only loosely observable from them, and matters as little.
  EXPECT_NEAR(a.time_offset, -0.03, 0.02);
  EXPECT_LT(GravityErrorDeg(c, a), 1.0);
}

TEST(AccelAlignmentTest, KeepsTheDeclaredRotationWhenTheDataCannotTellItWrong) {
  const Case c = MakeCase(300, 0, 0);
  const AccelAlignment a = AlignAccelerometer(c.accel, false, c.vision, Eigen::Matrix3d::Identity(), Defaults());
  ASSERT_TRUE(a.ok) << a.reason;
  std::printf("declared right: F %.1f (chi2(4) 0.99 = 13.28), estimated %d\n", a.f_statistic, a.estimated);
  if (!a.estimated) {
    EXPECT_TRUE(a.cam_from_accel.isApprox(Eigen::Matrix3d::Identity(), 0));
    EXPECT_EQ(a.time_offset, 0);
  }
  EXPECT_LT(GravityErrorDeg(c, a), 0.5);
}

TEST(AccelAlignmentTest, FastRotationLeavesNoQuasiStaticWindow) {
  const Case c = MakeCase(300, 20, 0.05, 10);
  const AccelAlignment a = AlignAccelerometer(c.accel, false, c.vision, Eigen::Matrix3d::Identity(), Defaults());
  EXPECT_FALSE(a.ok);
  EXPECT_NE(a.reason.find("tilted less than"), std::string::npos) << a.reason;
}

TEST(AccelAlignmentTest, ShortSessionHasTooFewWindows) {
  const Case c = MakeCase(60, 20, 0);
  const AccelAlignment a = AlignAccelerometer(c.accel, false, c.vision, Eigen::Matrix3d::Identity(), Defaults());
  EXPECT_FALSE(a.ok);
  EXPECT_NE(a.reason.find("needed"), std::string::npos) << a.reason;
}

}  // namespace
}  // namespace recon::test
