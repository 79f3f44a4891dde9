// A relative-pose measurement between two frames: what registration produces and the pose graph
// consumes. Failure is data: a registration that does not converge is an Edge with ok = false and a
// reason, never an exception.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include <string>

namespace recon {

// 6x6 information over the right perturbation delta = (rho, phi) of T_i_j, i.e. T = T_i_j * Exp(delta),
// rho the translation part (m) first, phi the rotation part (rad) second.
using Information6 = Eigen::Matrix<double, 6, 6>;

struct Edge {
  int i = -1;                      // session frame index of the reference frame
  int j = -1;                      // session frame index of the other frame
  double t_i = 0, t_j = 0;         // their timestamps, s
  std::string type = "odometry";   // odometry | loop | broken
  std::string method;              // which estimator produced it: 2d, 3d, combined, imu, motion_prior
  bool ok = false;                 // false: T_i_j is not a measurement (reason says why)
  std::string reason;              // why it failed, or notes on how it was obtained
  Eigen::Isometry3d T_i_j = Eigen::Isometry3d::Identity();  // maps points of frame j into frame i
  Information6 information = Information6::Zero();
  int inliers = 0;                 // correspondences supporting T_i_j
  double rmse = 0;                 // m, of the inlier 3D residuals
  nlohmann::json diagnostics = nlohmann::json::object();  // estimator-specific figures and timings
};

nlohmann::json EdgeToJson(const Edge& edge);
// Inverse of EdgeToJson; throws std::runtime_error on a malformed record.
Edge EdgeFromJson(const nlohmann::json& j);

// A 4x4 row-major list of an isometry, and back (for JSON).
nlohmann::json IsometryToJson(const Eigen::Isometry3d& T);
Eigen::Isometry3d IsometryFromJson(const nlohmann::json& j);

// A 6x6 information matrix as 36 row-major numbers, and back (throws std::runtime_error otherwise).
nlohmann::json InformationToJson(const Information6& info);
Information6 InformationFromJson(const nlohmann::json& j);

}  // namespace recon
