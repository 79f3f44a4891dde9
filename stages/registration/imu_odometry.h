// IMU odometry for the registration stage, a third estimate beside 2D and 3D: the session's IMU samples filtered
// (imu_filter.h), calibrated from the visual odometry of the frames already registered (gyro bias and
// gravity per window, imu_calibration.h; recalibrated every `window` seconds of reliable pairs), and
// turned into a relative camera pose with covariance for any frame pair by preintegration
// (preintegration.h) from the state of the earlier frame: pose, velocity and gravity in the world of
// the chain being built. Calibrations are causal (from the frames before), sliding windows. The velocity at a frame comes from the vision poses over the last
// `velocity_span` seconds of trusted pairs and the IMU increments over them (Forster eq. 26 solved for
// the velocity); across a vision gap it is carried on by the IMU itself.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <optional>
#include <string>
#include <vector>

#include "pipeline/config/options.h"
#include "pipeline/core/camera.h"
#include "stages/decode/session.h"
#include "stages/imu/imu_calibration.h"
#include "stages/imu/imu_filter.h"
#include "stages/imu/preintegration.h"

namespace recon {

// Options of the IMU as the pipeline uses it (YAML section `imu`).
struct ImuOptions {
  ImuFilterOptions filter;          // cutoff_hz, time_offset
  ImuNoise noise;                   // gyro/accel densities and random walks
  double velocity_span = 0.3;       // s, baseline of the vision velocity estimate at a frame
  double accel_bias_sigma = 0.05;   // m/s^2, per axis: the accelerometer bias is not estimated, only allowed for
  double first_calibration = 0.5;   // s of chain before the first calibration
  double recalibrate_every = 0.5;   // s between calibrations, each over the last imu_calibration.window seconds

  void Describe(OptionVisitor& v);
  // Throws OptionError(field, message).
  void Check() const;
};

// The IMU's view of one frame pair.
struct ImuPairEstimate {
  bool ok = false;
  std::string reason;                                        // why not, when !ok
  Eigen::Isometry3d T_i_j = Eigen::Isometry3d::Identity();   // camera j into camera i
  Information6 information = Information6::Zero();
  Eigen::Vector3d velocity_i = Eigen::Vector3d::Zero();      // camera velocity at t_i the estimate started from
  Eigen::Vector3d velocity_j = Eigen::Vector3d::Zero();      // camera velocity at t_j, world, m/s
  double velocity_variance_j = 0;                            // m^2/s^2 per axis, of velocity_j
  bool velocity_known = false;                               // velocity_i came from vision or the IMU chain
};

// State and calibration of the IMU along a chain of frames added in time order.
class ImuOdometry {
 public:
  // `initial_gravity_world` is gravity in the world (the first camera's frame) before any calibration.
  ImuOdometry(const SessionInfo& session, const ImuOptions& options, const ImuCalibrationOptions& calibration,
              const Eigen::Vector3d& initial_gravity_world);

  bool has_gyro() const { return has_gyro_; }

  // The estimate for (last frame added, t_j); requires a gyro, samples covering the interval and a
  // known velocity at the last frame. For frame index `from` earlier than the last, the state of that
  // frame is used (second neighbours).
  ImuPairEstimate Relative(size_t from, double t_j) const;

  // Appends frame k: its chain pose (the vote's, the state the IMU estimates start from), its pose by
  // vision alone (`vision_world_from_cam`: the chain of vision-only steps, bridged where vision failed),
  // whether the pair (k-1, k) was measured by vision that the vote trusted, and the IMU's estimate for
  // that pair (for the velocity across gaps). Calibration and velocities use the vision poses only, so
  // that the IMU is never calibrated against itself (the chain holds the gyro's rotation); they are
  // carried into the chain's frame through the two poses of the frame they are used at.
  void AddFrame(double t, const Eigen::Isometry3d& world_from_cam, const Eigen::Isometry3d& vision_world_from_cam,
                bool vision_trusted, const ImuPairEstimate& imu_for_pair);

  // The calibration windows computed so far (for run.json).
  const std::vector<ImuCalibration>& calibrations() const { return calibrations_; }
  // The calibration in force now (the latest window; none yet: initial gravity, zero bias); gravity in
  // the world of the vision-only chain.
  const ImuCalibration& current() const { return current_; }

 private:
  void Recalibrate();
  std::optional<Eigen::Vector3d> VisionVelocity(size_t k, double* variance) const;

  ImuOptions options_;
  ImuCalibrationOptions calibration_options_;
  std::vector<ImuSample> imu_;
  bool has_gyro_ = false;
  Eigen::Isometry3d cam_from_imu_ = Eigen::Isometry3d::Identity();
  ImuCalibration current_;
  std::vector<ImuCalibration> calibrations_;
  double last_calibration_t_ = 0;
  bool calibrated_ = false;

  std::vector<StampedPose> poses_;     // the chain so far
  std::vector<StampedPose> vision_;    // the vision-only chain (same frames)
  std::vector<bool> trusted_;          // trusted_[k]: pair (k-1, k); trusted_[0] false
  std::vector<Eigen::Vector3d> velocity_;   // world of the chain
  std::vector<double> velocity_variance_;
  std::vector<bool> velocity_known_;
};

}  // namespace recon
