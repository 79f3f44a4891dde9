// Small helpers on rotations and rigid transforms shared by the solvers and the checks.
#pragma once

#include <Eigen/Geometry>

#include <cmath>

namespace recon {

// The skew-symmetric ("hat") matrix of v: Skew(v) * x = v.cross(x).
inline Eigen::Matrix3d Skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d s;
  s << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return s;
}

// The rotation angle of R, degrees.
inline double RotationDeg(const Eigen::Matrix3d& R) { return Eigen::AngleAxisd(R).angle() * 180.0 / M_PI; }

// Rotation angle (deg) and translation length (m) of a relative transform, for diagnostics and checks.
inline double RotationDeg(const Eigen::Isometry3d& T) { return RotationDeg(Eigen::Matrix3d(T.linear())); }
inline double TranslationM(const Eigen::Isometry3d& T) { return T.translation().norm(); }

}  // namespace recon
