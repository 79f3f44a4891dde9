// Synthetic IMU measurements consistent with the trajectory and gravity.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "pipeline/synth/synth_options.h"
#include "pipeline/synth/trajectory.h"

namespace recon::synth {

// Gravity in the world frame of scene.h (z up), m/s^2.
inline Eigen::Vector3d GravityWorld() { return {0, 0, -9.81}; }

// One IMU sample in the IMU frame: the camera frame, unless synth.imu_mount_deg rotates it.
struct ImuSample {
  double t = 0;                                     // s from the first frame
  Eigen::Vector3d gyro = Eigen::Vector3d::Zero();   // rad/s
  Eigen::Vector3d accel = Eigen::Vector3d::Zero();  // specific force, m/s^2
};

// The constant biases the options imply: each axis gets +-bias with a sign drawn from the seed.
Eigen::Vector3d GyroBias(const SynthOptions& options);
Eigen::Vector3d AccelBias(const SynthOptions& options);

// Samples at t = k / imu_rate from 0 until at or after the trajectory's end:
//   gyro  = omega_body + gyro bias + white noise,
//   accel = R^T (a_world - g_world) + accel bias + white noise,
// with discrete noise std = density * sqrt(imu_rate). Deterministic for the seed.
std::vector<ImuSample> SimulateImu(const Trajectory& trajectory, const SynthOptions& options);

}  // namespace recon::synth
