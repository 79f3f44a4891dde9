#include "stages/registration/imu_odometry.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

namespace recon {
namespace {

// Gyro-bias uncertainty before the first calibration, rad/s per axis (a consumer MEMS gyro's
// turn-on bias is within ~0.5 deg/s = 0.009 rad/s).
constexpr double kUncalibratedGyroBiasSigma = 0.01;
// A vision velocity needs at least this share of velocity_span (else the position noise dominates).
constexpr double kMinSpanFraction = 0.33;

}  // namespace

void ImuOptions::Describe(OptionVisitor& v) {
  filter.Describe(v);
  noise.Describe(v);
  v.Field("velocity_span", &velocity_span, Range(0.01, 10).Doc("s, baseline of the vision velocity at a frame"));
  v.Field("accel_bias_sigma", &accel_bias_sigma,
          Range(0, 10).Doc("m/s^2 per axis, accelerometer bias allowed for (it is not estimated)"));
  v.Field("first_calibration", &first_calibration, Range(0.05, 3600).Doc("s of chain before the first calibration"));
  v.Field("recalibrate_every", &recalibrate_every,
          Range(0.05, 3600).Doc("s between calibrations, each over the last imu_calibration.window s"));
}

void ImuOptions::Check() const {
  CheckSpecs(*this);
  filter.Check();
  noise.Check();
}

ImuOdometry::ImuOdometry(const SessionInfo& session, const ImuOptions& options,
                         const ImuCalibrationOptions& calibration, const Eigen::Vector3d& initial_gravity_world)
    : options_(options),
      calibration_options_(calibration),
      imu_(FilterImu(session.imu, options.filter)),
      has_gyro_(session.imu_has_gyro),
      cam_from_imu_(session.cam_from_imu) {
  options_.Check();
  calibration_options_.Check();
  current_.gravity_world = initial_gravity_world;
  current_.gyro_bias_covariance = Eigen::Matrix3d::Identity() * kUncalibratedGyroBiasSigma * kUncalibratedGyroBiasSigma;
  current_.reason = "not calibrated yet: zero gyro bias, gravity from the first samples";
}

ImuPairEstimate ImuOdometry::Relative(size_t from, double t_j) const {
  ImuPairEstimate out;
  if (!has_gyro_) {
    out.reason = "no gyro";
    return out;
  }
  if (from >= poses_.size()) {
    out.reason = "no state at the first frame";
    return out;
  }
  if (!velocity_known_[from]) {
    out.reason = "velocity at the first frame not known yet";
    return out;
  }
  const double t_i = poses_[from].t;
  Preintegration pre(current_.gyro_bias, Eigen::Vector3d::Zero(), options_.noise);
  if (!pre.Integrate(imu_, t_i, t_j)) {
    out.reason = fmt::format("IMU samples do not cover [{:.3f}, {:.3f}] s", t_i, t_j);
    return out;
  }
  const double dt = t_j - t_i;
  Matrix6d bias_covariance = Matrix6d::Zero();
  bias_covariance.topLeftCorner<3, 3>() = current_.gyro_bias_covariance;
  bias_covariance.bottomRightCorner<3, 3>() =
      Eigen::Matrix3d::Identity() * options_.accel_bias_sigma * options_.accel_bias_sigma;
  bias_covariance += options_.noise.BiasDrift(dt);
  // Gravity from the vision world into the chain's, through frame i's two poses.
  const Eigen::Vector3d gravity = poses_[from].world_from_cam.linear() *
                                  (vision_[from].world_from_cam.linear().transpose() * current_.gravity_world);
  const ImuRelative rel =
      RelativePoseFromImu(pre.Delta(), poses_[from].world_from_cam, velocity_[from], gravity,
                          cam_from_imu_, Eigen::Matrix3d::Identity() * velocity_variance_[from], bias_covariance);
  if (!rel.ok) {
    out.reason = rel.reason;
    return out;
  }
  out.ok = true;
  out.T_i_j = rel.T_i_j;
  // The rotation is R_wci^T R_wci R_cb dR R_bc, computed through an inverse that assumes an exact
  // rotation: re-orthonormalised, or a chain bridged by the IMU amplifies round-off ~2x per frame.
  out.T_i_j.linear() = Eigen::Quaterniond(rel.T_i_j.linear()).normalized().toRotationMatrix();
  out.information = rel.information;
  out.velocity_i = velocity_[from];
  out.velocity_j = rel.velocity_j;
  out.velocity_known = true;
  // The velocity error grows with the unmodelled accelerometer bias and the white noise.
  const double ab = options_.accel_bias_sigma * dt;
  out.velocity_variance_j =
      velocity_variance_[from] + ab * ab + options_.noise.accel_density * options_.noise.accel_density * dt;
  return out;
}

std::optional<Eigen::Vector3d> ImuOdometry::VisionVelocity(size_t k, double* variance) const {
  if (!has_gyro_ || k == 0) return std::nullopt;
  // The earliest frame a with every pair a..k trusted and t_k - t_a within velocity_span.
  size_t a = k;
  while (a > 0 && trusted_[a] && poses_[k].t - poses_[a - 1].t <= options_.velocity_span) --a;
  const double T = poses_[k].t - poses_[a].t;
  if (a == k || T < kMinSpanFraction * options_.velocity_span) return std::nullopt;
  Preintegration pre(current_.gyro_bias, Eigen::Vector3d::Zero(), options_.noise);
  if (!pre.Integrate(imu_, poses_[a].t, poses_[k].t)) return std::nullopt;
  const ImuDelta& d = pre.Delta();
  // Forster eq. 26 for the IMU origins: p_k = p_a + v_a T + g T^2 / 2 + R_a dp, v_k = v_a + g T + R_a dv.
  const Eigen::Isometry3d wa = vision_[a].world_from_cam * cam_from_imu_;
  const Eigen::Isometry3d wk = vision_[k].world_from_cam * cam_from_imu_;
  const Eigen::Vector3d& g = current_.gravity_world;
  const Eigen::Vector3d v_a =
      (wk.translation() - wa.translation() - 0.5 * g * T * T - wa.linear() * d.dp) / T;
  const Eigen::Vector3d v_bk = v_a + g * T + wa.linear() * d.dv;
  const Eigen::Vector3d r = cam_from_imu_.inverse().translation();
  const double sp = calibration_options_.vo_position_sigma, ab = options_.accel_bias_sigma * T;
  *variance = 2 * sp * sp / (T * T) + ab * ab;
  const Eigen::Vector3d v_vision = v_bk + wk.linear() * d.omega_end.cross(r);
  return poses_[k].world_from_cam.linear() * (vision_[k].world_from_cam.linear().transpose() * v_vision);
}

void ImuOdometry::AddFrame(double t, const Eigen::Isometry3d& world_from_cam,
                           const Eigen::Isometry3d& vision_world_from_cam, bool vision_trusted,
                           const ImuPairEstimate& imu_for_pair) {
  poses_.push_back({t, world_from_cam});
  vision_.push_back({t, vision_world_from_cam});
  trusted_.push_back(poses_.size() > 1 && vision_trusted);
  const size_t k = poses_.size() - 1;
  double variance = 0;
  if (const auto v = VisionVelocity(k, &variance)) {
    velocity_.push_back(*v);
    velocity_variance_.push_back(variance);
    velocity_known_.push_back(true);
  } else if (imu_for_pair.ok) {
    velocity_.push_back(imu_for_pair.velocity_j);
    velocity_variance_.push_back(imu_for_pair.velocity_variance_j);
    velocity_known_.push_back(true);
  } else {
    velocity_.push_back(Eigen::Vector3d::Zero());
    velocity_variance_.push_back(0);
    velocity_known_.push_back(false);
  }
  if (!has_gyro_) return;
  const double since = t - (calibrated_ ? last_calibration_t_ : poses_.front().t);
  if (since >= (calibrated_ ? options_.recalibrate_every : options_.first_calibration)) Recalibrate();
}

void ImuOdometry::Recalibrate() {
  const double t = poses_.back().t;
  last_calibration_t_ = t;
  ImuCalibrationInput in;
  in.imu = imu_;
  in.has_gyro = has_gyro_;
  in.cam_from_imu = cam_from_imu_;
  in.noise = options_.noise;
  size_t first = poses_.size() - 1;
  while (first > 0 && t - poses_[first - 1].t <= calibration_options_.window) --first;
  for (size_t k = first; k < poses_.size(); ++k) {
    in.poses.push_back(vision_[k]);
    if (k > first) in.reliable.push_back(trusted_[k]);
  }
  ImuCalibrationOptions o = calibration_options_;
  o.window = std::max(o.window, t - poses_[first].t + 1e-6);  // exactly one window
  const ImuCalibrationTrack track = CalibrateImu(in, o);
  if (track.windows.empty()) return;
  const ImuCalibration& c = track.windows.front();
  calibrations_.push_back(c);
  if (!c.gyro_ok && !c.gravity_ok) return;  // tried again after the next window
  calibrated_ = true;
  if (c.gyro_ok) {
    current_.gyro_ok = true;
    current_.gyro_bias = c.gyro_bias;
    current_.gyro_bias_covariance = c.gyro_bias_covariance;
  }
  if (c.gravity_ok) {
    current_.gravity_ok = true;
    current_.gravity_world = c.gravity_world;
  }
  current_.t_begin = c.t_begin;
  current_.t_end = c.t_end;
  current_.reason = c.reason;
}

}  // namespace recon
