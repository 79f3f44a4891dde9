// The accelerometer's rotation into the camera and its time offset, estimated from the visual odometry
// instead of assumed: a real sensor's accelerometer is mounted in a frame of its own (nothing says a
// recording's accelerometer.txt is in the optical frame) and stamped by a host clock of its own.
//
// Model. Over a window around time t the accelerometer's mean specific force f (IMU frame, stamps
// shifted by the offset tau) is gravity minus the camera's own mean acceleration a_w, which vision
// measures from its positions:
//   R_wc(t) R_ci u(t + tau) = |g| g_w - a_w(t),   u = -f,
// with R_wc the camera's rotation from vision, R_ci the accelerometer-to-camera rotation and g_w the
// unit gravity in the vision world frame. For a fixed tau, R_ci and g_w are found by alternating
// least squares: g_w as the normalised mean of R_wc R_ci u + a_w, then R_ci as the rotation that best
// maps the u onto R_wc^T (|g| g_w - a_w) (Wahba's problem, solved by SVD: Markley 1988), robustly
// reweighted. tau is searched on a grid. The part of R_ci that the data cannot see (the rotation about gravity when the
// camera only yaws) does not matter: gravity edges only use R_ci u.
//
// Quasi-static windows (Tedaldi, Pretto, Menegatti 2014 use the same idea for calibration): the mean
// force is within max_force_error of |g|, and vision says gravity moved in the camera by less than the
// edge's own gravity_sigma during the window (a turn about gravity does not count: it leaves the
// accelerometer's direction as it is), so averaging over it cannot blur the direction by more than that.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <string>
#include <vector>

#include "stages/decode/session.h"

namespace recon {

struct AccelAlignmentOptions {
  double window = 0.2;            // s of samples averaged per window
  double max_force_error = 0.5;   // m/s^2: |mean force| - 9.81 beyond this is not quasi-static
  double max_turn_deg = 3;        // deg gravity may move in the camera within one window (vision), at most
  double max_time_offset = 0.1;   // s: offsets searched in [-max, +max]
  double time_step = 0.005;       // s, grid step of that search
  int min_windows = 10;           // quasi-static windows needed for an estimate
};

// One camera pose from vision, at a time in the session's clock.
struct VisionPose {
  double t = 0;
  Eigen::Isometry3d world_from_cam = Eigen::Isometry3d::Identity();
};

struct AccelAlignment {
  bool ok = false;
  std::string reason;                                              // why not, when !ok
  Eigen::Matrix3d cam_from_accel = Eigen::Matrix3d::Identity();    // R_ci
  double time_offset = 0;                                          // s: camera time t reads accelerometer stamps t + tau
  Eigen::Vector3d gravity_world = Eigen::Vector3d::UnitY();        // unit, vision world frame
  double sigma_deg = 0;          // robust spread (1.4826 MAD) of the residual angles at the estimate
  double rms_deg = 0;            // rms of the residual angles of the inliers
  double raw_sigma_deg = 0;      // the same spread without the vision acceleration: one window's own error
  double prior_error_deg = 0;    // angle between R_ci and the rotation the session declared
  bool estimated = false;        // R_ci and tau are the estimate (also when too few windows test the declaration);
                                 // false: the declared rotation and no offset
                                 // fit as well (the estimate was not significantly better), so they are kept
  double f_statistic = 0;        // (RSS_declared - RSS) / (RSS / (2n - 6)), against chi2(4)'s 0.99 quantile 13.28
  double tilt_range_deg = 0;     // largest angle between two inlier gravity directions in the camera:
                                 // how much of R_ci the data saw
  int windows = 0;               // windows considered (vision frames at least one window apart)
  int quasi_static = 0;          // of which quasi-static at the chosen offset
  int inliers = 0;               // of which within 3 sigma after the fit
};

// Estimates R_ci and tau from vision rotations (time order, one continuous vision stretch) and the
// accelerometer samples; `prior` is the rotation session.yaml declares (the search also starts from the
// 23 other axis-aligned rotations, so a sensor mounted at 90 or 180 degrees is found).
AccelAlignment AlignAccelerometer(const std::vector<ImuSample>& samples, bool has_gyro,
                                  const std::vector<VisionPose>& frames, const Eigen::Matrix3d& prior,
                                  const AccelAlignmentOptions& options);

// How fast gravity (g_w, world) moved in the camera between two vision rotations, deg/s: the
// quasi-static test of a window (a turn about gravity does not move it).
double GravityTiltRateDegPerS(const Eigen::Matrix3d& world_from_cam_before, double t_before,
                              const Eigen::Matrix3d& world_from_cam_after, double t_after, const Eigen::Vector3d& g_w);

// Unit gravity direction in the camera (-mean force rotated by R_ci) of the window at camera time t,
// and the window's mean force magnitude; false when the window has fewer than two samples.
bool AccelWindowDirection(const std::vector<ImuSample>& samples, bool has_gyro, double t, double window,
                          const Eigen::Matrix3d& cam_from_accel, Eigen::Vector3d* direction, double* magnitude);

}  // namespace recon
