#include "stages/optimisation/rigid_placement.h"

#include <ceres/ceres.h>
#include <fmt/format.h>

#include <memory>

#include "stages/optimisation/relative_pose_error.h"

namespace recon {

namespace {

// r(X) = RelativePoseError(world_from_i, X * chain_from_j): the chain pose composed inside the functor
// so that X is the only parameter.
class ChainPoseError {
 public:
  ChainPoseError(const RigidPlacementTerm& term)
      : fixed_(ToPoseBlock(term.world_from_i)),
        q_j_(Eigen::Quaterniond(term.chain_from_j.linear()).normalized()),
        p_j_(term.chain_from_j.translation()),
        inner_(term.T_i_j, term.information) {}

  template <typename T>
  bool operator()(const T* x, T* residual) const {
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> p_x(x);
    const Eigen::Map<const Eigen::Quaternion<T>> q_x(x + 3);
    const Eigen::Quaternion<T> q = q_x * q_j_.template cast<T>();
    const Eigen::Matrix<T, 3, 1> p = q_x * p_j_.template cast<T>() + p_x;
    T pose_j[7] = {p.x(), p.y(), p.z(), q.x(), q.y(), q.z(), q.w()};
    T pose_i[7];
    for (int k = 0; k < 7; ++k) pose_i[k] = T(fixed_[k]);
    return inner_(pose_i, pose_j, residual);
  }

 private:
  PoseBlock fixed_;
  Eigen::Quaterniond q_j_;
  Eigen::Vector3d p_j_;
  RelativePoseError inner_;
};

}  // namespace

RigidPlacementResult FitRigidPlacement(const std::vector<RigidPlacementTerm>& terms, const Eigen::Isometry3d& start,
                                       double huber_chi) {
  RigidPlacementResult out;
  out.world_from_chain = start;
  if (terms.empty()) {
    out.message = "no measurement";
    return out;
  }
  PoseBlock x = ToPoseBlock(start);
  ceres::Problem problem;
  std::vector<std::unique_ptr<ChainPoseError>> functors;
  for (const RigidPlacementTerm& t : terms) {
    auto* cost = new ceres::AutoDiffCostFunction<ChainPoseError, 6, 7>(new ChainPoseError(t));
    problem.AddResidualBlock(cost, huber_chi > 0 ? new ceres::HuberLoss(huber_chi) : nullptr, x.data());
    functors.push_back(std::make_unique<ChainPoseError>(t));
  }
  problem.SetManifold(x.data(), new ceres::ProductManifold<ceres::EuclideanManifold<3>, ceres::EigenQuaternionManifold>());
  ceres::Solver::Options options;
  options.linear_solver_type = ceres::DENSE_QR;
  options.max_num_iterations = 100;
  options.num_threads = 1;
  ceres::Solver::Summary summary;
  ceres::Solve(options, &problem, &summary);
  out.ok = summary.IsSolutionUsable();
  out.initial_cost = summary.initial_cost;
  out.final_cost = summary.final_cost;
  out.message = fmt::format("{}; {} iterations, cost {:.6g} -> {:.6g}", summary.message,
                            summary.iterations.size(), summary.initial_cost, summary.final_cost);
  out.world_from_chain = FromPoseBlock(x);
  for (const auto& f : functors) {
    double r[6];
    (*f)(x.data(), r);
    out.chi.push_back(Eigen::Map<const Eigen::Matrix<double, 6, 1>>(r).norm());
  }
  return out;
}

}  // namespace recon
