// IMU calibration from visual odometry, repeated every few seconds so that slowly drifting biases are tracked:
// per window of `window` seconds, the gyro bias from the VO rotations and gravity in the VO world
// frame together with the frame velocities from the VO positions, both linear least squares over
// the window's reliable frame pairs. The result is piecewise constant in time (CalibrationAt).
//
// Gyro bias (Forster T-RO 2017 eq. 44, as in ORB-SLAM3's / VINS-Mono's initialisation): for a span
// a..b of consecutive reliable pairs, dR_vo = dR_imu(b_g) ~ dR_imu(b0) Exp(J_R (b_g - b0)), so
//   Log(dR_imu(b0)^T dR_vo) = J_R db_g,
// solved for db_g weighted by the rotation covariance (preintegration + VO), re-linearised twice.
// Gravity and velocities (Forster eq. 26 solved for frame j, per pair i -> j, IMU origins, VO world frame w):
//   R_wi dp_ij = p_j - p_i - v_i dt - 1/2 g dt^2,    R_wi dv_ij = v_j - v_i - g dt,
// linear in the unknowns (v_0 .. v_n, g) given the VO poses; g is then scaled to gravity_magnitude.
// The accelerometer bias is not estimated (it is nearly indistinguishable from a gravity tilt over a
// few seconds); input.accel_bias is used as given. Without a gyro, the rotation between frames is
// taken from VO (the gyro samples are replaced by the VO rate of their frame pair): gravity and
// velocities are still estimated, the gyro bias is not.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <string>
#include <vector>

#include "pipeline/config/options.h"
#include "pipeline/core/camera.h"
#include "stages/decode/session.h"
#include "stages/imu/preintegration.h"

namespace recon {

// Options of the calibration (YAML section `imu_calibration`).
struct ImuCalibrationOptions {
  double window = 2.5;              // s, length of one calibration window
  int min_pairs = 10;               // reliable frame pairs a window needs for an estimate
  double max_span = 1.0;            // s, longest chain of pairs in one gyro-bias residual
  double vo_rotation_sigma_deg = 0.05;  // deg, VO rotation noise per span end (weights the bias fit)
  double vo_position_sigma = 0.003; // m, VO position noise per frame (weights the gravity fit)
  double max_rotation_residual_deg = 1.0;  // deg, a span this far off after the fit is dropped and refit
  double gravity_magnitude = 9.81;  // m/s^2, |g| imposed on the estimate; 0 = keep the estimated norm

  void Describe(OptionVisitor& v);
  // Throws OptionError(field, message): window > 0, min_pairs >= 1, sigmas > 0, ranges.
  void Check() const;
};

// A camera velocity at a frame time (world frame of the VO poses).
struct StampedVelocity {
  double t = 0;                                       // s
  Eigen::Vector3d velocity = Eigen::Vector3d::Zero(); // m/s, of the camera centre
};

// The calibration of one window [t_begin, t_end).
struct ImuCalibration {
  double t_begin = 0, t_end = 0;  // s
  int pairs = 0;                  // reliable frame pairs in the window
  bool gyro_ok = false;           // gyro_bias estimated
  Eigen::Vector3d gyro_bias = Eigen::Vector3d::Zero();             // rad/s, IMU frame
  Eigen::Matrix3d gyro_bias_covariance = Eigen::Matrix3d::Zero();  // (rad/s)^2
  double rotation_rms_deg = 0;    // rms of the gyro-bias residuals after the fit
  int spans_used = 0, spans_dropped = 0;
  bool gravity_ok = false;        // gravity_world and velocities estimated
  Eigen::Vector3d gravity_world = Eigen::Vector3d(0, 0, -9.81);    // m/s^2, VO world frame
  double gravity_norm_estimated = 0;   // m/s^2, |g| before scaling (far from 9.81: poor fit)
  std::vector<StampedVelocity> velocities;  // camera velocities at the window's frames
  std::string reason;             // what failed, or empty
};

// What the calibration runs on.
struct ImuCalibrationInput {
  std::vector<ImuSample> imu;       // on the camera clock, sorted (e.g. FilterImu's output)
  bool has_gyro = true;             // false: accelerometer-only session
  std::vector<StampedPose> poses;   // VO poses (world_from_cam) at frame times, sorted
  std::vector<bool> reliable;       // reliable[k]: pair (poses[k], poses[k+1]) is trusted; poses.size() - 1
  Eigen::Isometry3d cam_from_imu = Eigen::Isometry3d::Identity();
  ImuNoise noise;                   // IMU noise model (section `imu.noise`)
  Eigen::Vector3d accel_bias = Eigen::Vector3d::Zero();  // m/s^2, IMU frame, taken as known
};

// The piecewise estimate over a session.
struct ImuCalibrationTrack {
  std::vector<ImuCalibration> windows;  // in time order, contiguous
  // The window containing t (the first / last for t outside); a part it lacks (gyro bias, gravity)
  // comes from the nearest window in time that has it (noted in reason); not ok when none has.
  ImuCalibration CalibrationAt(double t) const;
};

// Calibrates over the whole session, windows starting at the first pose. A pair enters the window
// holding its first frame. Throws std::invalid_argument when `reliable` has the wrong size and
// OptionError for invalid options; poor data gives not-ok windows with a reason.
ImuCalibrationTrack CalibrateImu(const ImuCalibrationInput& input, const ImuCalibrationOptions& options);

}  // namespace recon
