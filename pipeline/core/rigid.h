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

// The adjoint of T for tangents ordered (rho, phi), translation first: Exp(Ad(T) d) = T Exp(d) T^-1.
inline Eigen::Matrix<double, 6, 6> AdjointSE3(const Eigen::Isometry3d& T) {
  Eigen::Matrix<double, 6, 6> A = Eigen::Matrix<double, 6, 6>::Zero();
  const Eigen::Matrix3d R = T.linear();
  A.topLeftCorner<3, 3>() = R;
  A.topRightCorner<3, 3>() = Skew(T.translation()) * R;
  A.bottomRightCorner<3, 3>() = R;
  return A;
}

// The exponential map of SE(3) for a tangent (rho, phi) (translation part first, edge.h's order):
// R = Exp_SO3(phi), t = V(phi) rho with V = I + (1 - cos a) / a^2 [phi]x + (a - sin a) / a^3 [phi]x^2,
// a = |phi| (series near a = 0). Exp(Log(T)) = T for rotations below pi.
inline Eigen::Isometry3d ExpSE3(const Eigen::Matrix<double, 6, 1>& xi) {
  const Eigen::Vector3d rho = xi.head<3>(), phi = xi.tail<3>();
  const double a = phi.norm();
  const Eigen::Matrix3d W = Skew(phi);
  double b, c;  // (1 - cos a) / a^2 and (a - sin a) / a^3
  if (a < 1e-5) {
    b = 0.5 - a * a / 24;
    c = 1.0 / 6 - a * a / 120;
  } else {
    b = (1 - std::cos(a)) / (a * a);
    c = (a - std::sin(a)) / (a * a * a);
  }
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  if (a > 0) T.linear() = Eigen::AngleAxisd(a, phi / a).toRotationMatrix();
  T.translation() = (Eigen::Matrix3d::Identity() + b * W + c * W * W) * rho;
  return T;
}

// The inverse of ExpSE3: (rho, phi) with phi = Log_SO3(R) and rho = V(phi)^-1 t.
inline Eigen::Matrix<double, 6, 1> LogSE3(const Eigen::Isometry3d& T) {
  const Eigen::AngleAxisd aa(Eigen::Matrix3d(T.linear()));
  const double a = aa.angle();
  const Eigen::Vector3d phi = a * aa.axis();
  const Eigen::Matrix3d W = Skew(phi);
  // V^-1 = I - W / 2 + (1 - a sin a / (2 (1 - cos a))) / a^2 W^2 (series near 0: 1/12).
  const double d = a < 1e-5 ? 1.0 / 12 + a * a / 720 : (1 - a * std::sin(a) / (2 * (1 - std::cos(a)))) / (a * a);
  Eigen::Matrix<double, 6, 1> xi;
  xi.head<3>() = (Eigen::Matrix3d::Identity() - 0.5 * W + d * W * W) * T.translation();
  xi.tail<3>() = phi;
  return xi;
}

// The pose a fraction s in [0, 1] of the way from A to B along the SE(3) geodesic: A Exp(s Log(A^-1 B)).
inline Eigen::Isometry3d InterpolateSE3(const Eigen::Isometry3d& A, const Eigen::Isometry3d& B, double s) {
  return A * ExpSE3(s * LogSE3(A.inverse() * B));
}

}  // namespace recon
