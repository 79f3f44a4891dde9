// Strapdown integration of the IMU samples between two frames. The samples are treated as a
// piecewise-linear signal in time (knots at the samples, the interval ends interpolated), so every
// step is one pair of consecutive knots:
//   rotation  R(b) = R(a) Exp((w(a) + w(b)) / 2 dt - b_g dt)          (midpoint rule on SO(3))
//   world acceleration  acc(t) = R_world_imu(t) (f(t) - b_a) + g
//   r(b) = r(a) + v(a) dt + dt^2 (2 acc(a) + acc(b)) / 6,  v(b) = v(a) + dt (acc(a) + acc(b)) / 2
// which is the constant-acceleration r_C = r_L + v_L dt + 1/2 a dt^2, v_C = v_L + a dt with the acceleration
// varying linearly over the step instead of held constant.
//
// Lever arm: the accelerometer measures the acceleration of the IMU's own origin, so integrating it
// moves the IMU origin exactly; the camera is then placed by the extrinsic. Only the velocities
// (the state's and the returned one are the camera's) are converted with v_cam = v_imu + w x r at
// the two ends; w's derivative (the tangential term) never enters.
#include "stages/registration/imu_prediction.h"

#include <algorithm>
#include <cmath>

namespace recon {
namespace {

Eigen::Quaterniond ExpSO3(const Eigen::Vector3d& w) {
  const double angle = w.norm();
  if (angle < 1e-12) return Eigen::Quaterniond(1, 0.5 * w.x(), 0.5 * w.y(), 0.5 * w.z()).normalized();
  return Eigen::Quaterniond(Eigen::AngleAxisd(angle, w / angle));
}

Eigen::Vector3d LogSO3(const Eigen::Quaterniond& q) {
  const Eigen::AngleAxisd aa(q);
  return aa.angle() * aa.axis();
}

ImuSample Interpolate(const ImuSample& a, const ImuSample& b, double t) {
  ImuSample s;
  s.t = t;
  const double span = b.t - a.t;
  const double u = span > 0 ? (t - a.t) / span : 0.0;
  s.gyro = (1 - u) * a.gyro + u * b.gyro;
  s.accel = (1 - u) * a.accel + u * b.accel;
  return s;
}

// The samples cover [t0, t1]: one at or before t0, one at or after t1.
bool Covers(const std::vector<ImuSample>& s, double t0, double t1) {
  return !s.empty() && t0 <= t1 && s.front().t <= t0 && s.back().t >= t1;
}

// The signal at time t, which the samples cover.
ImuSample SampleAt(const std::vector<ImuSample>& s, double t) {
  const auto later = std::upper_bound(s.begin(), s.end(), t, [](double v, const ImuSample& x) { return v < x.t; });
  if (later == s.end()) return s.back();
  if (later == s.begin()) return s.front();
  return Interpolate(*(later - 1), *later, t);
}

// Calls step(a, b) for consecutive knots of the signal over [t0, t1] (covered, t0 <= t1): t0, every
// sample strictly inside, t1. Returns the number of samples involved: from the last at or before
// t0 to the first at or after t1.
template <class Step>
int ForEachStep(const std::vector<ImuSample>& s, double t0, double t1, Step&& step) {
  const auto first_inside =
      std::upper_bound(s.begin(), s.end(), t0, [](double v, const ImuSample& x) { return v < x.t; });
  const auto last_needed =
      std::lower_bound(s.begin(), s.end(), t1, [](const ImuSample& x, double v) { return x.t < v; });
  ImuSample prev = SampleAt(s, t0);
  prev.t = t0;
  for (auto it = first_inside; it != s.end() && it->t < t1; ++it) {
    step(prev, *it);
    prev = *it;
  }
  if (t1 > prev.t) {
    ImuSample end = SampleAt(s, t1);
    end.t = t1;
    step(prev, end);
  }
  return static_cast<int>(last_needed - (first_inside - 1)) + 1;
}

}  // namespace

Eigen::Matrix3d IntegrateGyro(const std::vector<ImuSample>& samples, double t0, double t1,
                              const Eigen::Vector3d& gyro_bias, bool* ok) {
  const bool covered = Covers(samples, t0, t1);
  if (ok) *ok = covered;
  if (!covered) return Eigen::Matrix3d::Identity();
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
  ForEachStep(samples, t0, t1, [&](const ImuSample& a, const ImuSample& b) {
    q = (q * ExpSO3((0.5 * (a.gyro + b.gyro) - gyro_bias) * (b.t - a.t))).normalized();
  });
  return q.toRotationMatrix();
}

ImuPrediction PredictWithImu(const std::vector<ImuSample>& samples, bool has_gyro, double t_i, double t_j,
                             const ImuState& state, const Eigen::Isometry3d& cam_from_imu,
                             const Eigen::Matrix3d& rotation_fallback) {
  ImuPrediction out;
  if (!Covers(samples, t_i, t_j)) return out;
  const double duration = t_j - t_i;
  const Eigen::Matrix3d R_ci = cam_from_imu.linear();
  const Eigen::Isometry3d world_from_imu_i = state.world_from_cam * cam_from_imu;
  const Eigen::Matrix3d R_w_imu_i = world_from_imu_i.linear();
  // The camera's origin in the IMU frame: the lever arm r in v_cam = v_imu + R_world_imu (w x r).
  const Eigen::Vector3d r_cam = cam_from_imu.inverse().translation();

  // Without a gyro the IMU-frame rotation R_imui_imu(t) runs along the fallback's geodesic
  // (constant angular velocity), which also supplies w for the lever arm.
  const Eigen::Quaterniond q_fallback(Eigen::Matrix3d(R_ci.transpose() * rotation_fallback * R_ci));
  const Eigen::Vector3d w_fallback = duration > 0 ? Eigen::Vector3d(LogSO3(q_fallback) / duration)
                                                  : Eigen::Vector3d::Zero();
  const auto omega_at = [&](double t) -> Eigen::Vector3d {
    return has_gyro ? Eigen::Vector3d(SampleAt(samples, t).gyro - state.gyro_bias) : w_fallback;
  };
  const auto fallback_at = [&](double t) {
    return t >= t_j ? q_fallback : Eigen::Quaterniond::Identity().slerp((t - t_i) / duration, q_fallback);
  };

  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();  // R_imui_imu(t), integrated so far
  Eigen::Vector3d p = world_from_imu_i.translation();
  Eigen::Vector3d v = state.velocity - R_w_imu_i * omega_at(t_i).cross(r_cam);
  const auto world_accel = [&](const Eigen::Quaterniond& q_t, const ImuSample& s) -> Eigen::Vector3d {
    return R_w_imu_i * (q_t * (s.accel - state.accel_bias)) + state.gravity;
  };
  out.samples = ForEachStep(samples, t_i, t_j, [&](const ImuSample& a, const ImuSample& b) {
    const double dt = b.t - a.t;
    const Eigen::Quaterniond q_b =
        has_gyro ? (q * ExpSO3((0.5 * (a.gyro + b.gyro) - state.gyro_bias) * dt)).normalized() : fallback_at(b.t);
    const Eigen::Vector3d acc_a = world_accel(q, a), acc_b = world_accel(q_b, b);
    p += v * dt + dt * dt * (2 * acc_a + acc_b) / 6;
    v += 0.5 * dt * (acc_a + acc_b);
    q = q_b;
  });
  if (!has_gyro && duration > 0) q = q_fallback;  // exactly the fallback, whatever the knots

  Eigen::Isometry3d world_from_imu_j = Eigen::Isometry3d::Identity();
  world_from_imu_j.linear() = R_w_imu_i * q.toRotationMatrix();
  world_from_imu_j.translation() = p;
  const Eigen::Isometry3d world_from_cam_j = world_from_imu_j * cam_from_imu.inverse();
  out.T_i_j = state.world_from_cam.inverse() * world_from_cam_j;
  out.velocity_j = v + world_from_imu_j.linear() * omega_at(t_j).cross(r_cam);
  out.ok = true;
  return out;
}

Eigen::Vector3d EstimateGravityInCamera(const std::vector<ImuSample>& samples, double t0, double window,
                                        const Eigen::Isometry3d& cam_from_imu) {
  if (samples.empty()) return Eigen::Vector3d::Zero();
  const double begin = std::max(t0, samples.front().t), end = std::min(t0 + window, samples.back().t);
  if (begin > end) return Eigen::Vector3d::Zero();
  if (begin == end) return -(cam_from_imu.linear() * SampleAt(samples, begin).accel);
  // Time average of the specific force expressed in the IMU frame at `begin`: the gyro (zero when
  // the session has none) undoes the rotation during the window. Biases are unknown here.
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  ForEachStep(samples, begin, end, [&](const ImuSample& a, const ImuSample& b) {
    const double dt = b.t - a.t;
    const Eigen::Quaterniond q_b = (q * ExpSO3(0.5 * (a.gyro + b.gyro) * dt)).normalized();
    sum += 0.5 * dt * (q * a.accel + q_b * b.accel);
    q = q_b;
  });
  return -(cam_from_imu.linear() * sum / (end - begin));
}

}  // namespace recon
