// Predicting the relative camera motion between two frames from IMU samples by dead reckoning:
//   theta_C = theta_L + omega dt,   v_C = v_L + a dt,   r_C = r_L + v_L dt + 1/2 a dt^2,
// with gyro integration of the rotation (bias-corrected) and the accelerometer's specific force
// rotated into the world and gravity added back. With an accelerometer only (TUM's
// accelerometer.txt) there is no rotation rate: the rotation is predicted by the constant-velocity
// model and only the translation uses the accelerometer.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <vector>

#include "stages/decode/session.h"

namespace recon {

// What the prediction starts from at frame i.
struct ImuState {
  Eigen::Isometry3d world_from_cam = Eigen::Isometry3d::Identity();  // pose of frame i
  Eigen::Vector3d velocity = Eigen::Vector3d::Zero();                 // camera velocity in the world frame, m/s
  Eigen::Vector3d gravity = Eigen::Vector3d(0, 0, -9.81);             // in the world frame, m/s^2
  Eigen::Vector3d gyro_bias = Eigen::Vector3d::Zero();                // rad/s, IMU frame
  Eigen::Vector3d accel_bias = Eigen::Vector3d::Zero();               // m/s^2, IMU frame
};

struct ImuPrediction {
  bool ok = false;                      // false: not enough samples cover [t_i, t_j]
  Eigen::Isometry3d T_i_j = Eigen::Isometry3d::Identity();   // predicted, maps frame j into frame i
  Eigen::Vector3d velocity_j = Eigen::Vector3d::Zero();       // predicted world velocity at t_j
  int samples = 0;                      // IMU samples used
};

// Rotation of the IMU frame at t1 relative to t0 (R_imu0_imu1) from gyro samples, integrated with the
// midpoint rule on the exponential map, the interval ends interpolated linearly. `ok` false when the
// samples do not cover [t0, t1].
Eigen::Matrix3d IntegrateGyro(const std::vector<ImuSample>& samples, double t0, double t1,
                              const Eigen::Vector3d& gyro_bias, bool* ok);

// Predicts T_i_j over [t_i, t_j]. `cam_from_imu` maps IMU-frame points into the camera frame. With
// `has_gyro` false the rotation of `rotation_fallback` (e.g. the previous relative motion) is used.
ImuPrediction PredictWithImu(const std::vector<ImuSample>& samples, bool has_gyro, double t_i, double t_j,
                             const ImuState& state, const Eigen::Isometry3d& cam_from_imu,
                             const Eigen::Matrix3d& rotation_fallback);

// Gravity in the camera frame of time t0, from the mean specific force over [t0, t0 + window]
// (the camera assumed not to accelerate much): g_cam = -mean(R_cam_imu f). Used to seed ImuState.gravity
// when the session does not say where gravity points in our world frame (the first camera's frame).
Eigen::Vector3d EstimateGravityInCamera(const std::vector<ImuSample>& samples, double t0, double window,
                                        const Eigen::Isometry3d& cam_from_imu);

}  // namespace recon
