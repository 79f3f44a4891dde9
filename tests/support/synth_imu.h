// Helpers of the IMU tests that run on the synthetic trajectory (pipeline/synth: world z up,
// gravity (0, 0, -9.81), IMU frame = camera frame), header-only.
#pragma once

#include <Eigen/Geometry>

#include <vector>

#include "pipeline/synth/synth.h"
#include "stages/decode/session.h"

namespace recon::test {

// Generator options with exact IMU samples (noise and biases off), at handheld walking pace.
inline synth::SynthOptions NoiseFreeImuOptions(int frames = 150) {
  synth::SynthOptions o;
  o.frames = frames;
  o.lap_duration = 10;
  o.gyro_noise = o.accel_noise = o.gyro_bias = o.accel_bias = 0;
  return o;
}

// The generator's samples as the session reader gives them.
inline std::vector<ImuSample> ToSessionSamples(const std::vector<synth::ImuSample>& in) {
  std::vector<ImuSample> out;
  for (const synth::ImuSample& s : in) out.push_back({s.t, s.gyro, s.accel});
  return out;
}

// Angle of the rotation between a and b, degrees.
inline double RotationErrorDeg(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return Eigen::AngleAxisd(a.transpose() * b).angle() * 180 / 3.14159265358979323846;
}

}  // namespace recon::test
