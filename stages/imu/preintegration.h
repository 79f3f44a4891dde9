// IMU preintegration on the manifold (Forster, Carlone, Dellaert, Scaramuzza, "On-Manifold
// Preintegration for Real-Time Visual-Inertial Odometry", IEEE T-RO 2017; "Forster" below): the
// relative rotation, velocity and position increments between two instants in the IMU frame of the
// first (eqs. 26-27), their covariance (appendix A) and bias Jacobians (appendix B), the
// first-order bias update (eq. 44), and the relative camera pose they imply given the state at i.
//
// With an accelerometer only (no gyro) nothing here integrates: without the rotation, gravity cannot be
// removed from the specific force (1 deg of attitude error is 0.17 m/s^2 of false acceleration, 2 cm
// after 0.5 s), so no ImuRelative is produced. What remains usable is the gravity direction in the
// camera frame (GravityDirectionInCamera): 2 of the 3 rotational degrees of freedom (roll, pitch),
// as a check on a vision estimate (GravityDisagreementDeg). Yaw and translation are not observed.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <string>
#include <vector>

#include "pipeline/config/options.h"
#include "pipeline/core/edge.h"
#include "stages/decode/session.h"

namespace recon {

using Matrix9d = Eigen::Matrix<double, 9, 9>;
using Matrix6d = Eigen::Matrix<double, 6, 6>;

// Continuous-time noise of the IMU (Forster sec. IV; the Kalibr / datasheet convention).
// Defaults: a consumer MEMS IMU (MPU-6050 class: 0.005 deg/s/sqrt(Hz), 400 ug/sqrt(Hz)).
struct ImuNoise {
  double gyro_density = 1.7e-4;     // rad/s/sqrt(Hz), gyro white noise
  double accel_density = 4.0e-3;    // m/s^2/sqrt(Hz), accelerometer white noise
  double gyro_random_walk = 2.0e-5; // rad/s^2/sqrt(Hz), gyro bias drift
  double accel_random_walk = 3.0e-3; // m/s^3/sqrt(Hz), accelerometer bias drift

  void Describe(OptionVisitor& v);
  // Throws OptionError(field, message): every density >= 0.
  void Check() const;
  // Covariance of the bias drift over `seconds`, order (b_g, b_a): random walk^2 * seconds.
  Matrix6d BiasDrift(double seconds) const;
};

// The preintegrated increments over [t0, t1], in the IMU frame i of t0 (Forster eq. 26):
//   dR = R_i^T R_j,  dv = R_i^T (v_j - v_i - g dt),  dp = R_i^T (p_j - p_i - v_i dt - 1/2 g dt^2).
struct ImuDelta {
  double dt = 0;                                          // s, t1 - t0
  Eigen::Matrix3d dR = Eigen::Matrix3d::Identity();       // rotation of IMU frame j into IMU frame i
  Eigen::Vector3d dv = Eigen::Vector3d::Zero();           // m/s, frame i, gravity excluded
  Eigen::Vector3d dp = Eigen::Vector3d::Zero();           // m, frame i, gravity excluded
  Matrix9d covariance = Matrix9d::Zero();                 // of the noise (dphi, dv, dp): dR~ = dR Exp(dphi),
                                                          // dv~ = dv + dv_noise, dp~ = dp + dp_noise
  Eigen::Matrix3d dR_dbg = Eigen::Matrix3d::Zero();       // d Log(dR) / d b_g (right, eq. 44)
  Eigen::Matrix3d dv_dbg = Eigen::Matrix3d::Zero();       // d dv / d b_g
  Eigen::Matrix3d dv_dba = Eigen::Matrix3d::Zero();       // d dv / d b_a
  Eigen::Matrix3d dp_dbg = Eigen::Matrix3d::Zero();       // d dp / d b_g
  Eigen::Matrix3d dp_dba = Eigen::Matrix3d::Zero();       // d dp / d b_a
  Eigen::Vector3d gyro_bias = Eigen::Vector3d::Zero();    // rad/s, the bias the increments are for
  Eigen::Vector3d accel_bias = Eigen::Vector3d::Zero();   // m/s^2
  Eigen::Vector3d omega_begin = Eigen::Vector3d::Zero();  // rad/s, bias-corrected rate at t0, IMU frame
  Eigen::Vector3d omega_end = Eigen::Vector3d::Zero();    // rad/s, bias-corrected rate at t1 (lever arm)
  int samples = 0;                                        // IMU samples inside or at the ends
};

// Accumulates ImuDelta from samples. The signal is piecewise linear between samples (the interval
// ends interpolated); each step uses the midpoint rule: the rotation with the mean rate
// Exp(((w_a + w_b)/2 - b_g) dt), the acceleration as the mean of the two ends rotated into frame i.
// Covariance and Jacobians are propagated with Forster's first-order matrices at the step's mean
// values, which is exact to first order in dt.
class Preintegration {
 public:
  Preintegration(const Eigen::Vector3d& gyro_bias, const Eigen::Vector3d& accel_bias, const ImuNoise& noise);

  // Integrates [t0, t1] onto what has been integrated so far: after the first call t0 must equal
  // End(). Returns false, changing nothing, when the samples do not cover [t0, t1] (one at or before
  // t0, one at or after t1), t1 < t0, or the interval does not continue the previous one.
  bool Integrate(const std::vector<ImuSample>& samples, double t0, double t1);

  const ImuDelta& Delta() const { return delta_; }
  // The increments for other biases by the first-order update of Forster eq. 44 (valid while the
  // change is small, ~0.01 rad/s over 1 s); covariance and Jacobians are kept.
  ImuDelta Corrected(const Eigen::Vector3d& gyro_bias, const Eigen::Vector3d& accel_bias) const;
  bool Started() const { return started_; }
  double Begin() const { return begin_; }  // s, t0 of the first interval
  double End() const { return end_; }      // s, t1 of the last interval

 private:
  void Step(const ImuSample& a, const ImuSample& b);

  ImuNoise noise_;
  ImuDelta delta_;
  bool started_ = false;
  double begin_ = 0, end_ = 0;
};

// The relative camera pose the IMU predicts from the state at frame i.
struct ImuRelative {
  bool ok = false;                                           // false: delta empty (reason says why)
  std::string reason;
  Eigen::Isometry3d T_i_j = Eigen::Isometry3d::Identity();   // camera j into camera i
  Information6 information = Information6::Zero();          // edge.h convention, camera frames
  Eigen::Vector3d velocity_j = Eigen::Vector3d::Zero();      // camera velocity at t_j, world, m/s
};

// Forster eq. 26 solved for frame j, in the IMU frame b, mapped to the camera c through cam_from_imu = T_c_b:
//   R_wbj = R_wbi dR,  p_wbj = p_wbi + v_bi dt + 1/2 g dt^2 + R_wbi dp,  v_bj = v_bi + g dt + R_wbi dv,
// with the lever arm v_b = v_c - R_wb (w x r), r the camera origin in the IMU frame.
// Covariance, right perturbation (rho, phi) of T_bi_bj = (dR, t), t = R_wbi^T (v_bi dt + g dt^2/2) + dp:
//   rho = dR^T (dp_noise + dt u_noise),  phi = dphi,   u = R_wbi^T v_bi,
// i.e. Sigma_b = G Sigma9 G^T + [dR^T dt^2 Sigma_u dR, 0; 0, 0], G = [0 0 dR^T; I 0 0], with Sigma9 the
// preintegration covariance plus J_b bias_covariance J_b^T (J_b the 9x6 bias Jacobian), and
// Sigma_u = R_wbi^T velocity_covariance R_wbi. Camera frames: T_ci_cj = T_cb T_bi_bj T_cb^-1 so
// xi_c = Ad(T_cb) xi_b, Ad = [R, [t]x R; 0, R]. The attitude error of frame i (which moves g in
// frame i) and the noise of the rates in the lever arm are not included.
// `velocity_covariance` is of velocity_i_world (m^2/s^2); `bias_covariance` of the biases the delta
// was computed for, order (b_g, b_a), e.g. the calibration's plus ImuNoise::BiasDrift.
ImuRelative RelativePoseFromImu(const ImuDelta& delta, const Eigen::Isometry3d& world_from_cam_i,
                                const Eigen::Vector3d& velocity_i_world, const Eigen::Vector3d& gravity_world,
                                const Eigen::Isometry3d& cam_from_imu, const Eigen::Matrix3d& velocity_covariance,
                                const Matrix6d& bias_covariance = Matrix6d::Zero());

// Where gravity points in the camera frame at time t, from the accelerometer alone.
struct GravityDirection {
  bool ok = false;                                      // false: no samples in the window or ~free fall
  Eigen::Vector3d direction = Eigen::Vector3d::Zero();  // unit, camera frame at t, pointing down
  double magnitude = 0;    // m/s^2, |mean specific force|; far from 9.81 = the camera was accelerating
  double spread_deg = 0;   // rms angle of the individual samples' force to the mean (motion + noise)
  int samples = 0;
};

// The mean specific force over [t - window/2, t + window/2] is -g when the camera's mean acceleration
// over the window is negligible. With has_gyro the samples are first rotated into the IMU frame of t
// (raw rates minus gyro_bias); without, the camera is assumed not to rotate within the window (keep it
// short then, ~0.2 s). Gives roll and pitch only.
GravityDirection GravityDirectionInCamera(const std::vector<ImuSample>& samples, double t, double window,
                                          const Eigen::Isometry3d& cam_from_imu, bool has_gyro,
                                          const Eigen::Vector3d& gyro_bias = Eigen::Vector3d::Zero());

// Roll/pitch check of a relative pose: the angle between gravity seen in frame i and gravity of frame j
// carried into frame i by T_i_j (R_i_j g_j vs g_i), degrees. Blind to the rotation about gravity.
double GravityDisagreementDeg(const Eigen::Isometry3d& T_i_j, const Eigen::Vector3d& gravity_cam_i,
                              const Eigen::Vector3d& gravity_cam_j);

}  // namespace recon
