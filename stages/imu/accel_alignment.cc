#include "stages/imu/accel_alignment.h"

#include <Eigen/SVD>
#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>

#include "stages/imu/preintegration.h"

namespace recon {
namespace {

constexpr double kGravity = 9.81;
constexpr double kDeg = 180 / 3.14159265358979323846;

double AngleDeg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::atan2(a.cross(b).norm(), a.dot(b)) * kDeg;
}

double RotationAngleDeg(const Eigen::Matrix3d& R) {
  return std::acos(std::clamp(0.5 * (R.trace() - 1), -1.0, 1.0)) * kDeg;
}

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  const size_t m = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + static_cast<long>(m), v.end());
  return v[m];
}

// The 24 rotations that map the axes onto signed axes.
std::vector<Eigen::Matrix3d> AxisRotations() {
  std::vector<Eigen::Matrix3d> out;
  const std::array<std::array<int, 3>, 6> perms = {{{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}}};
  for (const auto& p : perms)
    for (int signs = 0; signs < 8; ++signs) {
      Eigen::Matrix3d R = Eigen::Matrix3d::Zero();
      for (int r = 0; r < 3; ++r) R(r, p[static_cast<size_t>(r)]) = (signs >> r & 1) ? -1 : 1;
      if (R.determinant() > 0) out.push_back(R);
    }
  return out;
}

// One quasi-static window: u = -(mean specific force), IMU frame, m/s^2; the camera rotation; the
// camera's mean acceleration over the window from the vision positions (world, m/s^2). The model is
// R_wc R_ci u = |g| g_w - a_w.
struct Pair {
  Eigen::Vector3d u;
  Eigen::Matrix3d R_wc;
  Eigen::Vector3d a_w = Eigen::Vector3d::Zero();
  size_t frame = 0;  // index into the vision frames
};

struct Fit {
  Eigen::Matrix3d R_ci = Eigen::Matrix3d::Identity();
  Eigen::Vector3d g_w = Eigen::Vector3d::UnitY();
  std::vector<double> residual_deg;
  double median_deg = 1e9;
};

std::vector<double> Residuals(const std::vector<Pair>& pairs, const Eigen::Matrix3d& R_ci, const Eigen::Vector3d& g_w) {
  std::vector<double> r;
  r.reserve(pairs.size());
  for (const Pair& p : pairs) r.push_back(AngleDeg(R_ci * p.u, p.R_wc.transpose() * (kGravity * g_w - p.a_w)));
  return r;
}

// Alternating least squares from R_ci = start, weights 0/1 (inliers): g_w from R_ci, then R_ci from g_w.
void Alternate(const std::vector<Pair>& pairs, const std::vector<double>& w, Fit* fit) {
  for (int iter = 0; iter < 100; ++iter) {
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    for (size_t k = 0; k < pairs.size(); ++k) sum += w[k] * (pairs[k].R_wc * fit->R_ci * pairs[k].u + pairs[k].a_w);
    if (sum.norm() < 1e-12) return;
    fit->g_w = sum.normalized();
    // Wahba: maximise sum w v_k^T R u_k with v_k = R_wc^T (|g| g_w - a_w); H = sum w v u^T = U S V^T,
    // R = U D V^T.
    Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
    for (size_t k = 0; k < pairs.size(); ++k)
      H += w[k] * (pairs[k].R_wc.transpose() * (kGravity * fit->g_w - pairs[k].a_w)) * pairs[k].u.transpose();
    const Eigen::JacobiSVD<Eigen::Matrix3d> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
    Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
    D(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1 : 1;
    const Eigen::Matrix3d R = svd.matrixU() * D * svd.matrixV().transpose();
    const double change = RotationAngleDeg(R * fit->R_ci.transpose());
    fit->R_ci = R;
    if (change < 1e-9) break;
  }
}

// A robust fit from one start: all windows, then twice the windows within 3 sigma (1.4826 MAD) of the fit.
Fit RobustFit(const std::vector<Pair>& pairs, const Eigen::Matrix3d& start) {
  Fit fit;
  fit.R_ci = start;
  std::vector<double> w(pairs.size(), 1.0);
  for (int round = 0; round < 3; ++round) {
    Alternate(pairs, w, &fit);
    fit.residual_deg = Residuals(pairs, fit.R_ci, fit.g_w);
    fit.median_deg = Median(fit.residual_deg);
    // 0.05 deg: below it the spread is the accelerometer's quantisation, not the model's.
    const double gate = 3 * std::max(1.4826 * fit.median_deg, 0.05);
    for (size_t k = 0; k < pairs.size(); ++k) w[k] = fit.residual_deg[k] <= gate ? 1.0 : 0.0;
  }
  return fit;
}

// The camera centre's velocity at time t (world, m/s): the least-squares slope of the vision
// positions within half_span of t, false with fewer than two frames there.
bool VelocityAt(const std::vector<VisionPose>& frames, double t, double half_span, Eigen::Vector3d* v) {
  const auto first = std::lower_bound(frames.begin(), frames.end(), t - half_span,
                                      [](const VisionPose& f, double x) { return f.t < x; });
  const auto last = std::upper_bound(frames.begin(), frames.end(), t + half_span,
                                     [](double x, const VisionPose& f) { return x < f.t; });
  if (last - first < 2) return false;
  double mean_t = 0;
  Eigen::Vector3d mean_p = Eigen::Vector3d::Zero();
  for (auto it = first; it != last; ++it) mean_t += it->t, mean_p += it->world_from_cam.translation();
  const double n = static_cast<double>(last - first);
  mean_t /= n;
  mean_p /= n;
  double stt = 0;
  Eigen::Vector3d stp = Eigen::Vector3d::Zero();
  for (auto it = first; it != last; ++it) {
    stt += (it->t - mean_t) * (it->t - mean_t);
    stp += (it->t - mean_t) * (it->world_from_cam.translation() - mean_p);
  }
  if (stt <= 0) return false;
  *v = stp / stt;
  return true;
}

// The camera's mean acceleration over [t - window/2, t + window/2] from the vision positions: the
// change of velocity across the window over its duration, which is what the accelerometer's mean force
// over the window contains besides gravity.
bool MeanAcceleration(const std::vector<VisionPose>& frames, double t, double window, Eigen::Vector3d* a) {
  Eigen::Vector3d v0, v1;
  if (!VelocityAt(frames, t - 0.5 * window, 0.25 * window, &v0) || !VelocityAt(frames, t + 0.5 * window, 0.25 * window, &v1))
    return false;
  *a = (v1 - v0) / window;
  return true;
}

}  // namespace

double GravityTiltRateDegPerS(const Eigen::Matrix3d& world_from_cam_before, double t_before,
                              const Eigen::Matrix3d& world_from_cam_after, double t_after, const Eigen::Vector3d& g_w) {
  return AngleDeg(world_from_cam_before.transpose() * g_w, world_from_cam_after.transpose() * g_w) /
         std::max(t_after - t_before, 1e-9);
}

bool AccelWindowDirection(const std::vector<ImuSample>& samples, bool has_gyro, double t, double window,
                          const Eigen::Matrix3d& cam_from_accel, Eigen::Vector3d* direction, double* magnitude) {
  Eigen::Isometry3d cam_from_imu = Eigen::Isometry3d::Identity();
  cam_from_imu.linear() = cam_from_accel;
  const GravityDirection g = GravityDirectionInCamera(samples, t, window, cam_from_imu, has_gyro);
  if (!g.ok) return false;
  *direction = g.direction;
  *magnitude = g.magnitude;
  return true;
}

AccelAlignment AlignAccelerometer(const std::vector<ImuSample>& samples, bool has_gyro,
                                  const std::vector<VisionPose>& frames, const Eigen::Matrix3d& prior,
                                  const AccelAlignmentOptions& o) {
  AccelAlignment out;
  out.cam_from_accel = prior;
  // Windows at vision frames at least one window apart (independent samples), with a neighbour on each
  // side for the vision rotation rate.
  std::vector<size_t> at;
  double last = -1e300;
  for (size_t k = 1; k + 1 < frames.size(); ++k) {
    if (frames[k].t < last + o.window) continue;
    last = frames[k].t;
    at.push_back(k);
  }
  out.windows = static_cast<int>(at.size());
  const auto pairs_at = [&](const std::vector<size_t>& ks, double tau) {
    std::vector<Pair> pairs;
    for (size_t k : ks) {
      Eigen::Vector3d u;
      double magnitude = 0;
      if (!AccelWindowDirection(samples, has_gyro, frames[k].t + tau, o.window, Eigen::Matrix3d::Identity(), &u,
                                &magnitude))
        continue;
      if (std::abs(magnitude - kGravity) > o.max_force_error) continue;
      Eigen::Vector3d a_w;
      if (!MeanAcceleration(frames, frames[k].t, o.window, &a_w)) continue;
      pairs.push_back({magnitude * u, frames[k].world_from_cam.linear(), a_w, k});
    }
    return pairs;
  };
  // From the declared rotation first; another start must be clearly (10 %) better to win, so that what
  // the data cannot decide stays as declared.
  const auto fit_from = [&](const std::vector<Pair>& pairs, const std::vector<Eigen::Matrix3d>& starts) {
    Fit fit = RobustFit(pairs, prior);
    for (const Eigen::Matrix3d& start : starts) {
      Fit other = RobustFit(pairs, start);
      if (other.median_deg < 0.9 * fit.median_deg) fit = std::move(other);
    }
    return fit;
  };
  // Pass 1, every window at tau = 0 from the 24 axis-aligned starts: gravity in the world frame, enough
  // to tell how fast vision saw the camera tilt (turning about gravity does not move the accelerometer).
  const std::vector<Pair> all = pairs_at(at, 0);
  if (static_cast<int>(all.size()) < o.min_windows) {
    out.reason = fmt::format("{} of {} windows have a mean force within {} m/s^2 of 9.81, {} needed", all.size(),
                             at.size(), o.max_force_error, o.min_windows);
    return out;
  }
  const Fit first = fit_from(all, AxisRotations());
  std::vector<size_t> still;
  for (size_t k : at) {
    const double rate = GravityTiltRateDegPerS(frames[k - 1].world_from_cam.linear(), frames[k - 1].t,
                                               frames[k + 1].world_from_cam.linear(), frames[k + 1].t, first.g_w);
    if (rate * o.window <= o.max_turn_deg) still.push_back(k);
  }
  if (static_cast<int>(still.size()) < o.min_windows) {
    out.reason = fmt::format("{} of {} windows tilted less than {} deg within {} s, {} needed", still.size(),
                             at.size(), o.max_turn_deg, o.window, o.min_windows);
    return out;
  }
  // Pass 2, the windows that did not tilt, over the offsets in order of |tau| (the smallest of equally
  // good offsets wins), each from the declared rotation and the best fit so far.
  std::vector<double> offsets = {0};
  const int steps = static_cast<int>(std::floor(o.max_time_offset / o.time_step + 1e-9));
  for (int s = 1; s <= steps; ++s) offsets.push_back(s * o.time_step), offsets.push_back(-s * o.time_step);
  Fit best;
  std::vector<Pair> best_pairs;
  for (double tau : offsets) {
    std::vector<Pair> pairs = pairs_at(still, tau);
    if (static_cast<int>(pairs.size()) < o.min_windows) continue;
    Fit fit = fit_from(pairs, {best_pairs.empty() ? first.R_ci : best.R_ci});
    if (fit.median_deg < best.median_deg - 1e-9) {
      best = std::move(fit);
      best_pairs = std::move(pairs);
      out.time_offset = tau;
    }
  }
  if (best_pairs.empty()) {
    out.reason = fmt::format("fewer than {} quasi-static windows (mean force within {} m/s^2 of 9.81) at any offset",
                             o.min_windows, o.max_force_error);
    return out;
  }
  out.ok = true;
  out.quasi_static = static_cast<int>(best_pairs.size());
  const double best_sigma = 1.4826 * best.median_deg;
  const double gate = 3 * std::max(best_sigma, 0.05);
  // The declared rotation with no offset, on the same (inlier) windows, gravity refitted: the estimate
  // replaces it only when it fits significantly better. Nested least squares with 4 more parameters
  // (rotation 3, offset 1) over 2 residuals per window: (RSS_declared - RSS) / (RSS / (2n - 6)) is
  // ~chi2(4) when the declared model is right; 13.28 is its 0.99 quantile.
  std::vector<Pair> kept, declared;  // the estimate's inlier windows that also have one at tau = 0, and those
  for (size_t k = 0; k < best_pairs.size(); ++k) {
    if (best.residual_deg[k] > gate) continue;
    const Pair& p = best_pairs[k];
    Eigen::Vector3d u;
    double magnitude = 0;
    if (!AccelWindowDirection(samples, has_gyro, frames[p.frame].t, o.window, Eigen::Matrix3d::Identity(), &u, &magnitude))
      continue;
    kept.push_back(p);
    declared.push_back({magnitude * u, p.R_wc, p.a_w, p.frame});
  }
  Eigen::Vector3d g_declared = Eigen::Vector3d::Zero();
  for (const Pair& p : declared) g_declared += p.R_wc * prior * p.u + p.a_w;
  const auto rss = [](const std::vector<double>& r) {
    double sum = 0;
    for (double x : r) sum += (x / kDeg) * (x / kDeg);
    return sum;
  };
  // Too few windows to test the declaration (or no gravity from it): the estimate stands.
  const bool testable = static_cast<int>(declared.size()) >= o.min_windows && g_declared.norm() > 1e-9;
  if (testable) g_declared.normalize();
  const std::vector<double> r_declared = testable ? Residuals(declared, prior, g_declared) : std::vector<double>();
  const double rss_best = rss(Residuals(kept, best.R_ci, best.g_w));
  const double dof = std::max(2.0 * static_cast<double>(kept.size()) - 6, 1.0);
  out.f_statistic = testable ? (rss(r_declared) - rss_best) / std::max(rss_best / dof, 1e-300) : 0;
  out.estimated = !testable || out.f_statistic > 13.28;
  if (!out.estimated) {
    best.R_ci = prior;
    best.g_w = g_declared;
    best_pairs = declared;
    best.residual_deg = r_declared;
    best.median_deg = Median(r_declared);
    out.time_offset = 0;
  }
  out.cam_from_accel = best.R_ci;
  out.gravity_world = best.g_w;
  out.sigma_deg = 1.4826 * best.median_deg;
  double sum_sq = 0;
  std::vector<Eigen::Vector3d> seen;
  for (size_t k = 0; k < best_pairs.size(); ++k) {
    if (best.residual_deg[k] > 3 * std::max(out.sigma_deg, 0.05)) continue;
    ++out.inliers;
    sum_sq += best.residual_deg[k] * best.residual_deg[k];
    seen.push_back(best.R_ci * best_pairs[k].u);
  }
  out.rms_deg = std::sqrt(sum_sq / std::max(out.inliers, 1));
  // What one window's direction is worth without the vision acceleration (a keyframe's gravity edge
  // cannot use it: it matters after a break in vision): the spread of the raw directions at the estimate.
  std::vector<double> raw;
  for (const Pair& p : best_pairs) raw.push_back(AngleDeg(best.R_ci * p.u, p.R_wc.transpose() * best.g_w));
  out.raw_sigma_deg = 1.4826 * Median(raw);
  out.prior_error_deg = RotationAngleDeg(best.R_ci * prior.transpose());
  for (size_t a = 0; a < seen.size(); ++a)
    for (size_t b = a + 1; b < seen.size(); ++b) out.tilt_range_deg = std::max(out.tilt_range_deg, AngleDeg(seen[a], seen[b]));
  return out;
}

}  // namespace recon
