// Preintegration steps follow Forster (T-RO 2017): increments eq. 26-27 (with the midpoint rule),
// noise propagation appendix A, bias Jacobians appendix B, bias update eq. 44.
#include "stages/imu/preintegration.h"

#include <Eigen/Cholesky>
#include <Eigen/LU>

#include <algorithm>
#include <cmath>

#include "pipeline/core/rigid.h"

namespace recon {

void ImuNoise::Describe(OptionVisitor& v) {
  v.Field("gyro_density", &gyro_density, AtLeast(0).Doc("rad/s/sqrt(Hz), gyro white noise density"));
  v.Field("accel_density", &accel_density, AtLeast(0).Doc("m/s^2/sqrt(Hz), accelerometer white noise density"));
  v.Field("gyro_random_walk", &gyro_random_walk, AtLeast(0).Doc("rad/s^2/sqrt(Hz), gyro bias random walk"));
  v.Field("accel_random_walk", &accel_random_walk, AtLeast(0).Doc("m/s^3/sqrt(Hz), accelerometer bias random walk"));
}

void ImuNoise::Check() const {
  CheckSpecs(*this);
}

Matrix6d ImuNoise::BiasDrift(double seconds) const {
  Matrix6d c = Matrix6d::Zero();
  c.topLeftCorner<3, 3>().diagonal().setConstant(gyro_random_walk * gyro_random_walk * seconds);
  c.bottomRightCorner<3, 3>().diagonal().setConstant(accel_random_walk * accel_random_walk * seconds);
  return c;
}

namespace {

Eigen::Matrix3d ExpSO3(const Eigen::Vector3d& w) {
  const double angle = w.norm();
  if (angle < 1e-12) return Eigen::Matrix3d::Identity() + Skew(w);
  return Eigen::AngleAxisd(angle, w / angle).toRotationMatrix();
}

// Right Jacobian of SO(3) (Forster sec. II, the first-order Exp(phi + dphi) expansion).
Eigen::Matrix3d RightJacobian(const Eigen::Vector3d& w) {
  const double a = w.norm();
  const Eigen::Matrix3d W = Skew(w);
  if (a < 1e-6) return Eigen::Matrix3d::Identity() - 0.5 * W + W * W / 6;
  return Eigen::Matrix3d::Identity() - (1 - std::cos(a)) / (a * a) * W + (a - std::sin(a)) / (a * a * a) * W * W;
}

Eigen::Matrix3d Orthonormalised(const Eigen::Matrix3d& R) {
  return Eigen::Quaterniond(R).normalized().toRotationMatrix();
}

// The piecewise-linear signal at time t (clamped to the ends).
ImuSample SampleAt(const std::vector<ImuSample>& s, double t) {
  const auto later = std::upper_bound(s.begin(), s.end(), t, [](double v, const ImuSample& x) { return v < x.t; });
  if (later == s.end()) return s.back();
  if (later == s.begin()) return s.front();
  const ImuSample& a = *(later - 1);
  const ImuSample& b = *later;
  const double u = b.t > a.t ? (t - a.t) / (b.t - a.t) : 0.0;
  return {t, (1 - u) * a.gyro + u * b.gyro, (1 - u) * a.accel + u * b.accel};
}

}  // namespace

Preintegration::Preintegration(const Eigen::Vector3d& gyro_bias, const Eigen::Vector3d& accel_bias,
                               const ImuNoise& noise)
    : noise_(noise) {
  noise_.Check();
  delta_.gyro_bias = gyro_bias;
  delta_.accel_bias = accel_bias;
}

bool Preintegration::Integrate(const std::vector<ImuSample>& s, double t0, double t1) {
  if (s.empty() || !(t0 <= t1) || s.front().t > t0 || s.back().t < t1) return false;
  if (started_ && std::abs(t0 - end_) > 1e-9) return false;
  if (!started_) {
    begin_ = t0;
    delta_.omega_begin = SampleAt(s, t0).gyro - delta_.gyro_bias;
    started_ = true;
  }
  end_ = t1;
  // Knots: t0, every sample strictly inside, t1.
  ImuSample prev = SampleAt(s, t0);
  const auto inside = std::upper_bound(s.begin(), s.end(), t0, [](double v, const ImuSample& x) { return v < x.t; });
  for (auto it = inside; it != s.end() && it->t < t1; ++it) {
    Step(prev, *it);
    prev = *it;
    ++delta_.samples;
  }
  const ImuSample last = SampleAt(s, t1);
  if (t1 > prev.t) Step(prev, last);
  delta_.samples += 2;  // the samples bracketing the ends
  delta_.omega_end = last.gyro - delta_.gyro_bias;
  return true;
}

void Preintegration::Step(const ImuSample& a, const ImuSample& b) {
  const double dt = b.t - a.t;
  if (!(dt > 0)) return;
  ImuDelta& d = delta_;
  const Eigen::Vector3d w = 0.5 * (a.gyro + b.gyro) - d.gyro_bias;
  const Eigen::Vector3d acc_a = a.accel - d.accel_bias, acc_b = b.accel - d.accel_bias;
  const Eigen::Vector3d acc = 0.5 * (acc_a + acc_b);  // body-frame mean, for the linearisation
  const Eigen::Matrix3d dRk = ExpSO3(w * dt), Jr = RightJacobian(w * dt);
  const Eigen::Matrix3d R_next = d.dR * dRk;
  const Eigen::Vector3d acc_i = 0.5 * (d.dR * acc_a + R_next * acc_b);  // midpoint, in frame i
  const Eigen::Matrix3d R_acc = d.dR * Skew(acc);
  const double dt2 = dt * dt;

  // Noise propagation, Forster appendix A: Sigma' = A Sigma A^T + B Sigma_eta B^T with the
  // discrete noise Sigma_eta = density^2 / dt (sec. IV: Cov(eta_d) = Cov(eta) / dt).
  Matrix9d A = Matrix9d::Identity();
  A.block<3, 3>(0, 0) = dRk.transpose();
  A.block<3, 3>(3, 0) = -R_acc * dt;
  A.block<3, 3>(6, 0) = -0.5 * R_acc * dt2;
  A.block<3, 3>(6, 3) = Eigen::Matrix3d::Identity() * dt;
  Eigen::Matrix<double, 9, 3> Bg = Eigen::Matrix<double, 9, 3>::Zero(), Ba = Eigen::Matrix<double, 9, 3>::Zero();
  Bg.block<3, 3>(0, 0) = Jr * dt;
  Ba.block<3, 3>(3, 0) = d.dR * dt;
  Ba.block<3, 3>(6, 0) = 0.5 * d.dR * dt2;
  const double qg = noise_.gyro_density * noise_.gyro_density / dt;
  const double qa = noise_.accel_density * noise_.accel_density / dt;
  d.covariance = A * d.covariance * A.transpose() + qg * Bg * Bg.transpose() + qa * Ba * Ba.transpose();

  // Bias Jacobians, Forster appendix B (right-hand sides use the values before the step).
  d.dp_dba += d.dv_dba * dt - 0.5 * d.dR * dt2;
  d.dp_dbg += d.dv_dbg * dt - 0.5 * R_acc * d.dR_dbg * dt2;
  d.dv_dba -= d.dR * dt;
  d.dv_dbg -= R_acc * d.dR_dbg * dt;
  d.dR_dbg = dRk.transpose() * d.dR_dbg - Jr * dt;

  // Increments (eq. 26 as a recursion), midpoint rule.
  d.dp += d.dv * dt + 0.5 * acc_i * dt2;
  d.dv += acc_i * dt;
  d.dR = Orthonormalised(R_next);
  d.dt += dt;
}

ImuDelta Preintegration::Corrected(const Eigen::Vector3d& gyro_bias, const Eigen::Vector3d& accel_bias) const {
  ImuDelta d = delta_;
  const Eigen::Vector3d dbg = gyro_bias - delta_.gyro_bias, dba = accel_bias - delta_.accel_bias;
  // Forster eq. 44.
  d.dR = Orthonormalised(delta_.dR * ExpSO3(delta_.dR_dbg * dbg));
  d.dv = delta_.dv + delta_.dv_dbg * dbg + delta_.dv_dba * dba;
  d.dp = delta_.dp + delta_.dp_dbg * dbg + delta_.dp_dba * dba;
  d.omega_begin -= dbg;
  d.omega_end -= dbg;
  d.gyro_bias = gyro_bias;
  d.accel_bias = accel_bias;
  return d;
}

ImuRelative RelativePoseFromImu(const ImuDelta& delta, const Eigen::Isometry3d& world_from_cam_i,
                                const Eigen::Vector3d& velocity_i_world, const Eigen::Vector3d& gravity_world,
                                const Eigen::Isometry3d& cam_from_imu, const Eigen::Matrix3d& velocity_covariance,
                                const Matrix6d& bias_covariance) {
  ImuRelative out;
  if (!(delta.dt > 0)) {
    out.reason = "empty preintegration interval";
    return out;
  }
  const double dt = delta.dt;
  const Eigen::Isometry3d imu_from_cam = cam_from_imu.inverse();
  const Eigen::Vector3d r = imu_from_cam.translation();  // camera origin in the IMU frame (lever arm)
  const Eigen::Isometry3d world_from_imu_i = world_from_cam_i * cam_from_imu;
  const Eigen::Matrix3d R_wbi = world_from_imu_i.linear();
  const Eigen::Vector3d v_bi = velocity_i_world - R_wbi * delta.omega_begin.cross(r);

  // Forster eq. 26 solved for frame j.
  Eigen::Isometry3d world_from_imu_j = Eigen::Isometry3d::Identity();
  world_from_imu_j.linear() = R_wbi * delta.dR;
  world_from_imu_j.translation() =
      world_from_imu_i.translation() + v_bi * dt + 0.5 * gravity_world * dt * dt + R_wbi * delta.dp;
  const Eigen::Vector3d v_bj = v_bi + gravity_world * dt + R_wbi * delta.dv;
  out.T_i_j = world_from_cam_i.inverse() * (world_from_imu_j * imu_from_cam);
  out.velocity_j = v_bj + world_from_imu_j.linear() * delta.omega_end.cross(r);

  // Sigma9 with the bias uncertainty through the bias Jacobians.
  Eigen::Matrix<double, 9, 6> Jb = Eigen::Matrix<double, 9, 6>::Zero();
  Jb.block<3, 3>(0, 0) = delta.dR_dbg;
  Jb.block<3, 3>(3, 0) = delta.dv_dbg;
  Jb.block<3, 3>(3, 3) = delta.dv_dba;
  Jb.block<3, 3>(6, 0) = delta.dp_dbg;
  Jb.block<3, 3>(6, 3) = delta.dp_dba;
  const Matrix9d sigma9 = delta.covariance + Jb * bias_covariance * Jb.transpose();

  // IMU-frame relative pose: rho = dR^T (dp_noise + dt u_noise), phi = dphi.
  Eigen::Matrix<double, 6, 9> G = Eigen::Matrix<double, 6, 9>::Zero();
  G.block<3, 3>(0, 6) = delta.dR.transpose();
  G.block<3, 3>(3, 0) = Eigen::Matrix3d::Identity();
  Matrix6d sigma_b = G * sigma9 * G.transpose();
  const Eigen::Matrix3d sigma_u = R_wbi.transpose() * velocity_covariance * R_wbi;
  sigma_b.topLeftCorner<3, 3>() += dt * dt * delta.dR.transpose() * sigma_u * delta.dR;

  // Camera frames: xi_c = Ad(T_cb) xi_b.
  const Eigen::Matrix3d R_cb = cam_from_imu.linear();
  Matrix6d Ad = Matrix6d::Zero();
  Ad.block<3, 3>(0, 0) = R_cb;
  Ad.block<3, 3>(0, 3) = Skew(cam_from_imu.translation()) * R_cb;
  Ad.block<3, 3>(3, 3) = R_cb;
  Matrix6d sigma_c = Ad * sigma_b * Ad.transpose();
  sigma_c = 0.5 * (sigma_c + sigma_c.transpose());
  // A floor keeps the inverse finite for a noise-free model (1e-6 m, 1e-6 rad standard deviation).
  sigma_c.diagonal().array() += 1e-12;
  out.information = sigma_c.ldlt().solve(Matrix6d::Identity());
  out.ok = true;
  return out;
}

GravityDirection GravityDirectionInCamera(const std::vector<ImuSample>& samples, double t, double window,
                                          const Eigen::Isometry3d& cam_from_imu, bool has_gyro,
                                          const Eigen::Vector3d& gyro_bias) {
  GravityDirection out;
  const auto first = std::lower_bound(samples.begin(), samples.end(), t - 0.5 * window,
                                      [](const ImuSample& x, double v) { return x.t < v; });
  const auto last = std::upper_bound(samples.begin(), samples.end(), t + 0.5 * window,
                                     [](double v, const ImuSample& x) { return v < x.t; });
  if (last - first < 2) return out;
  // R_k: IMU frame of sample k into the frame of the first sample (identity without a gyro).
  std::vector<Eigen::Matrix3d> R(static_cast<size_t>(last - first), Eigen::Matrix3d::Identity());
  Eigen::Matrix3d R_t = Eigen::Matrix3d::Identity();
  for (auto it = first + 1; has_gyro && it != last; ++it) {
    const size_t k = static_cast<size_t>(it - first);
    const Eigen::Vector3d w = 0.5 * ((it - 1)->gyro + it->gyro) - gyro_bias;
    R[k] = Orthonormalised(R[k - 1] * ExpSO3(w * (it->t - (it - 1)->t)));
    if ((it - 1)->t <= t && t < it->t) R_t = R[k - 1] * ExpSO3(w * (t - (it - 1)->t));
  }
  if (has_gyro && (last - 1)->t <= t) R_t = R.back();
  std::vector<Eigen::Vector3d> f;  // specific forces in the IMU frame of t
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (auto it = first; it != last; ++it) {
    f.push_back(R_t.transpose() * R[static_cast<size_t>(it - first)] * it->accel);
    mean += f.back();
  }
  mean /= static_cast<double>(f.size());
  out.samples = static_cast<int>(f.size());
  out.magnitude = mean.norm();
  if (out.magnitude < 0.5) return out;  // free fall or no signal: no direction
  double sum_sq = 0;
  for (const Eigen::Vector3d& x : f) {
    const double angle = std::atan2(x.cross(mean).norm(), x.dot(mean));
    sum_sq += angle * angle;
  }
  out.spread_deg = std::sqrt(sum_sq / static_cast<double>(f.size())) * 180 / 3.14159265358979323846;
  out.direction = -(cam_from_imu.linear() * mean).normalized();
  out.ok = true;
  return out;
}

double GravityDisagreementDeg(const Eigen::Isometry3d& T_i_j, const Eigen::Vector3d& gravity_cam_i,
                              const Eigen::Vector3d& gravity_cam_j) {
  const Eigen::Vector3d a = gravity_cam_i.normalized(), b = (T_i_j.linear() * gravity_cam_j).normalized();
  return std::atan2(a.cross(b).norm(), a.dot(b)) * 180 / 3.14159265358979323846;
}

}  // namespace recon
