// The ground-truth camera trajectory as a smooth, closed-form function of time, with the analytic
// derivatives the IMU simulation needs.
//
// Handheld-like: the camera walks an elliptic loop around the room centre (world frame of scene.h,
// z up) looking outwards at the walls and furniture, slightly down, with a gently varying look
// direction, a bobbing height and a small hand shake. Every periodic term makes a whole number of
// cycles per lap, so the pose after one lap equals the start pose exactly.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <vector>

#include "pipeline/synth/synth_options.h"

namespace recon::synth {

// A smooth signal: offset + rate * t + sum of amplitude * sin(omega * t + phase).
struct Waveform {
  struct Term {
    double amplitude, omega, phase;
  };
  double offset = 0;  // value at t = 0 without the sine terms
  double rate = 0;    // linear drift per second
  std::vector<Term> terms;

  double Value(double t) const;
  double Rate(double t) const;   // first derivative
  double Accel(double t) const;  // second derivative
  // Adds a sine making `cycles` whole cycles per `period` seconds.
  void Add(double amplitude, int cycles, double period, double phase);
};

// Pose and derivatives at one instant.
struct TrajectoryState {
  Eigen::Isometry3d world_from_cam = Eigen::Isometry3d::Identity();
  Eigen::Vector3d velocity = Eigen::Vector3d::Zero();          // of the camera centre, world, m/s
  Eigen::Vector3d acceleration = Eigen::Vector3d::Zero();      // of the camera centre, world, m/s^2
  Eigen::Vector3d angular_velocity = Eigen::Vector3d::Zero();  // camera (body) frame, rad/s
};

class Trajectory {
 public:
  explicit Trajectory(const SynthOptions& options);

  // Session length: time of the last frame, s from the first.
  double Duration() const { return duration_; }
  // Length of one lap, s (equal to Duration() unless lap_duration is set).
  double LapDuration() const { return period_; }

  // Pose at time t (s from the first frame); defined for every t (periodic beyond the session).
  Eigen::Isometry3d WorldFromCam(double t) const;
  // Pose, velocity, acceleration (world) and body angular velocity at time t.
  TrajectoryState State(double t) const;

 private:
  double duration_ = 0;
  double period_ = 0;
  double start_ = 0;  // s along the path at the session's t = 0 (start_lap)
  double radius_x_ = 1, radius_y_ = 1;
  Waveform theta_;                        // angle along the loop, rad
  Waveform height_;                       // camera height, m
  Waveform yaw_, pitch_, roll_;           // look direction: yaw on top of theta_, pitch up, roll; rad
  Waveform shake_x_, shake_y_, shake_z_;  // hand shake of the position, m
};

}  // namespace recon::synth
