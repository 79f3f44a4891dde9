// The relative-pose residual of a pose-graph edge as a Ceres cost functor,
// shared by the pose-graph optimiser and the bundle adjustment (which keeps the
// graph's edges beside its landmarks). An internal header of the solvers: it
// speaks Ceres, the public headers do not.
#pragma once

#include <ceres/ceres.h>

#include <array>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>

#include "pipeline/core/edge.h"

namespace recon {

// One pose as a Ceres parameter block: x y z qx qy qz qw (a world_from_cam; the quaternion in Eigen's
// memory order, for ceres::EigenQuaternionManifold).
using PoseBlock = std::array<double, 7>;

inline PoseBlock ToPoseBlock(const Eigen::Isometry3d& T) {
  const Eigen::Quaterniond q = Eigen::Quaterniond(T.linear()).normalized();
  const Eigen::Vector3d p = T.translation();
  return {p.x(), p.y(), p.z(), q.x(), q.y(), q.z(), q.w()};
}

inline Eigen::Isometry3d FromPoseBlock(const PoseBlock& v) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::Quaterniond(v[6], v[3], v[4], v[5]).normalized().toRotationMatrix();
  T.translation() = Eigen::Vector3d(v[0], v[1], v[2]);
  return T;
}

// S with S^T S = information: the Cholesky factor L^T when information is
// positive definite, else diag(sqrt(max(lambda, 0))) V^T from its
// eigen-decomposition (rank-deficient information).
inline Eigen::Matrix<double, 6, 6> SqrtInformation(const Information6& information) {
  const Information6 sym = 0.5 * (information + information.transpose());
  const Eigen::LLT<Information6> llt(sym);
  if (llt.info() == Eigen::Success) return llt.matrixU();
  const Eigen::SelfAdjointEigenSolver<Information6> eig(sym);
  return eig.eigenvalues().cwiseMax(0.0).cwiseSqrt().asDiagonal() * eig.eigenvectors().transpose();
}

// r = S [R_meas^T (t_est - t_meas); 2 vec(q_meas^-1 q_est)] with T_est = T_i^-1
// T_j (optimiser.h), as in Ceres's pose_graph_3d but with the translation error
// expressed in the measured frame, which makes it the right perturbation of
// T_meas that Information6 is defined over.
class RelativePoseError {
 public:
  RelativePoseError(const Eigen::Isometry3d& T_i_j, const Information6& information)
      : q_meas_inv_(Eigen::Quaterniond(T_i_j.linear()).normalized().conjugate()),
        R_meas_t_(T_i_j.linear().transpose()),
        t_meas_(T_i_j.translation()),
        sqrt_information_(SqrtInformation(information)) {}

  template <typename T>
  bool operator()(const T* pose_i, const T* pose_j, T* residual) const {
    using Vec3 = Eigen::Matrix<T, 3, 1>;
    const Eigen::Map<const Vec3> p_i(pose_i), p_j(pose_j);
    const Eigen::Map<const Eigen::Quaternion<T>> q_i(pose_i + 3), q_j(pose_j + 3);
    const Eigen::Quaternion<T> q_i_inv = q_i.conjugate();
    const Eigen::Quaternion<T> q_est = q_i_inv * q_j;
    const Vec3 t_est = q_i_inv * (p_j - p_i);
    const Eigen::Quaternion<T> dq = q_meas_inv_.template cast<T>() * q_est;
    // q and -q are one rotation: take the representative near the identity so
    // that 2 vec(dq) ~ phi.
    const T sign = dq.w() < T(0) ? T(-1) : T(1);
    Eigen::Matrix<T, 6, 1> e;
    e.template head<3>() = R_meas_t_.template cast<T>() * (t_est - t_meas_.template cast<T>());
    e.template tail<3>() = T(2) * sign * dq.vec();
    Eigen::Map<Eigen::Matrix<T, 6, 1>> r(residual);
    r = sqrt_information_.template cast<T>() * e;
    return true;
  }

  // Pose blocks [x y z qx qy qz qw] of world_from_i and world_from_j.
  static ceres::CostFunction* Create(const Eigen::Isometry3d& T_i_j, const Information6& information) {
    return new ceres::AutoDiffCostFunction<RelativePoseError, 6, 7, 7>(new RelativePoseError(T_i_j, information));
  }

 private:
  Eigen::Quaterniond q_meas_inv_;
  Eigen::Matrix3d R_meas_t_;
  Eigen::Vector3d t_meas_;
  Eigen::Matrix<double, 6, 6> sqrt_information_;
};

}  // namespace recon
