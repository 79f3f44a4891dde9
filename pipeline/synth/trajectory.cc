#include "pipeline/synth/trajectory.h"

#include <algorithm>
#include <cmath>

#include "pipeline/synth/random.h"

namespace recon::synth {
namespace {

constexpr double kTwoPi = 6.283185307179586;

// Camera axes (x right, y down, z forward) in a body frame that looks along +x with z up.
Eigen::Matrix3d CamInBody() {
  Eigen::Matrix3d c;
  c.col(0) = Eigen::Vector3d(0, -1, 0);
  c.col(1) = Eigen::Vector3d(0, 0, -1);
  c.col(2) = Eigen::Vector3d(1, 0, 0);
  return c;
}

}  // namespace

double Waveform::Value(double t) const {
  double v = offset + rate * t;
  for (const Term& k : terms) v += k.amplitude * std::sin(k.omega * t + k.phase);
  return v;
}

double Waveform::Rate(double t) const {
  double v = rate;
  for (const Term& k : terms) v += k.amplitude * k.omega * std::cos(k.omega * t + k.phase);
  return v;
}

double Waveform::Accel(double t) const {
  double v = 0;
  for (const Term& k : terms) v -= k.amplitude * k.omega * k.omega * std::sin(k.omega * t + k.phase);
  return v;
}

void Waveform::Add(double amplitude, int cycles, double period, double phase) {
  terms.push_back({amplitude, kTwoPi * cycles / period, phase});
}

Trajectory::Trajectory(const SynthOptions& o)
    : duration_(o.Duration()),
      period_(o.lap_duration > 0 ? o.lap_duration : o.Duration()),
      radius_x_(o.loop_radius_x),
      radius_y_(o.loop_radius_y) {
  start_ = o.start_lap * period_;
  Rng rng(StreamSeed(o.seed, Stream::kTrajectory));
  const double p = period_;
  const auto phase = [&] { return rng.Uniform(0, kTwoPi); };
  // Whole cycles per lap closest to a frequency in Hz (at least one).
  const auto cycles = [&](double hz) { return std::max(1, static_cast<int>(std::lround(hz * p))); };

  // Along the loop at a varying pace: theta' = (2 pi / p)(1 + 0.16 cos(.)) stays positive.
  theta_.offset = phase();
  theta_.rate = kTwoPi / p;
  theta_.Add(0.08, 2, p, phase());
  height_.offset = o.camera_height;
  height_.Add(0.08, 3, p, phase());
  // Looking outwards (yaw = theta) with a sway of up to ~14 degrees, 17 degrees down, some roll.
  yaw_.Add(0.2, 2, p, phase());
  yaw_.Add(0.05, 5, p, phase());
  pitch_.offset = -0.3;
  pitch_.Add(0.12, 3, p, phase());
  roll_.Add(0.04, 2, p, phase());

  // Hand shake: a few incommensurate-looking frequencies between 1 and 4 Hz.
  const double angle = o.shake_angle_deg * kTwoPi / 360.0;
  for (Waveform* w : {&yaw_, &pitch_, &roll_}) {
    w->Add(angle, cycles(1.7), p, phase());
    w->Add(0.6 * angle, cycles(2.9), p, phase());
  }
  double offset_hz = 0;
  for (Waveform* w : {&shake_x_, &shake_y_, &shake_z_}) {
    w->Add(o.shake, cycles(1.1 + offset_hz), p, phase());
    w->Add(0.6 * o.shake, cycles(2.3 + offset_hz), p, phase());
    w->Add(0.4 * o.shake, cycles(3.7 + offset_hz), p, phase());
    offset_hz += 0.15;
  }
  // Fast rotation, drawn last so that sessions without it keep every phase above.
  if (o.sway_deg > 0) {
    const double sway = o.sway_deg * kTwoPi / 360.0;
    pitch_.Add(sway, cycles(1.0), p, phase());
    roll_.Add(sway, cycles(1.3), p, phase());
  }
}

Eigen::Isometry3d Trajectory::WorldFromCam(double t) const { return State(t).world_from_cam; }

TrajectoryState Trajectory::State(double session_t) const {
  const double t = session_t + start_;  // every waveform is periodic over a lap: a later start, the same path
  const double th = theta_.Value(t), th1 = theta_.Rate(t), th2 = theta_.Accel(t);
  const double c = std::cos(th), s = std::sin(th);
  TrajectoryState st;
  const Eigen::Vector3d p(radius_x_ * c + shake_x_.Value(t), radius_y_ * s + shake_y_.Value(t),
                          height_.Value(t) + shake_z_.Value(t));
  st.velocity = Eigen::Vector3d(-radius_x_ * s * th1 + shake_x_.Rate(t), radius_y_ * c * th1 + shake_y_.Rate(t),
                                height_.Rate(t) + shake_z_.Rate(t));
  st.acceleration =
      Eigen::Vector3d(-radius_x_ * (c * th1 * th1 + s * th2) + shake_x_.Accel(t),
                      radius_y_ * (-s * th1 * th1 + c * th2) + shake_y_.Accel(t), height_.Accel(t) + shake_z_.Accel(t));

  // R = Rz(yaw) Ry(-pitch) Rx(roll) C: yaw about world up, then pitch (positive looks up), roll.
  const double yaw = th + yaw_.Value(t), pitch = pitch_.Value(t), roll = roll_.Value(t);
  const double yaw1 = th1 + yaw_.Rate(t), pitch1 = pitch_.Rate(t), roll1 = roll_.Rate(t);
  const Eigen::Matrix3d a = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  const Eigen::Matrix3d ab = a * Eigen::AngleAxisd(-pitch, Eigen::Vector3d::UnitY()).toRotationMatrix();
  const Eigen::Matrix3d abd = ab * Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitX()).toRotationMatrix();
  const Eigen::Matrix3d r = abd * CamInBody();
  // d/dt (A B D) (A B D)^T = [yaw' z + A (-pitch' y) + A B (roll' x)]x, the world angular velocity.
  const Eigen::Vector3d omega_world = yaw1 * Eigen::Vector3d::UnitZ() - pitch1 * a.col(1) + roll1 * ab.col(0);
  st.angular_velocity = r.transpose() * omega_world;
  st.world_from_cam.linear() = r;
  st.world_from_cam.translation() = p;
  return st;
}

}  // namespace recon::synth
