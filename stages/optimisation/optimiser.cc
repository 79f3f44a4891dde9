#include "stages/optimisation/optimiser.h"
#include "stages/optimisation/relative_pose_error.h"

#include <ceres/ceres.h>
#include <ceres/manifold.h>
#include <ceres/product_manifold.h>
#include <fmt/format.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include <algorithm>
#include <array>
#include <chrono>
#include <memory>
#include <numeric>

namespace recon {

void OptimiserOptions::Describe(OptionVisitor& v) {
  v.Field("loss", &loss,
          OneOf({"none", "huber", "cauchy"}).Doc("robust loss on loop edges (others are never robustified)"));
  v.Field("loss_scale", &loss_scale,
          Range(1e-9, 1e9).Doc("where the robust loss bends, in whitened-residual units (chi)"));
  v.Field("outlier_rejection", &outlier_rejection,
          OneOf({"none", "switchable", "prune"}).Doc("false-loop handling: switch variables, or chi2 pruning"));
  v.Field("switch_prior_sigma", &switch_prior_sigma,
          Range(1e-9, 1e9).Doc("std dev of the switch prior, dimensionless"));
  v.Field("prune_chi2", &prune_chi2, Range(1e-9, 1e12).Doc("chi2 above which a loop edge is pruned (6 dof)"));
  v.Field("prune_rounds", &prune_rounds, Range(1, 100).Doc("prune-and-re-optimise rounds, at most"));
  v.Field("max_iterations", &max_iterations, Range(1, 100000).Doc("Levenberg-Marquardt iterations per solve, at most"));
  v.Field("function_tolerance", &function_tolerance, Range(0, 1).Doc("relative cost change that ends a solve"));
  v.Field("imu_factors", &imu_factors,
          Any().Doc("add preintegrated IMU edges between keyframes (sessions the registration fused with a gyro)"));
  v.Field("gravity_factors", &gravity_factors,
          OneOf({"auto", "on", "off"}).Doc("roll/pitch edges from the accelerometer: auto = accelerometer-only sessions"));
  v.Field("gravity_sigma_deg", &gravity_sigma_deg, Range(1e-3, 90).Doc("std dev of one window's gravity direction (at least), and the turn a quasi-static window may make, deg"));
  v.Field("gravity_alignment", &gravity_alignment,
          OneOf({"vision", "declared"})
              .Doc("accelerometer-to-camera rotation and time offset: estimated from vision, or as session.yaml declares"));
  v.Field("gravity_max_time_offset", &gravity_max_time_offset,
          Range(0, 5).Doc("s: accelerometer time offsets searched in [-max, +max] by the vision alignment"));
  v.Field("gravity_window", &gravity_window, Range(1e-3, 10).Doc("s of accelerometer samples around a keyframe"));
  v.Field("gravity_max_force_error", &gravity_max_force_error,
          Range(0, 100).Doc("m/s^2: windows whose mean force is farther from 9.81 are skipped"));
}

PoseGraphEdge BuildGravityEdge(int i, int j, const Eigen::Isometry3d& T_i_j, const Eigen::Vector3d& gravity_i,
                               const Eigen::Vector3d& gravity_j, double sigma_rad) {
  const Eigen::Vector3d gi = gravity_i.normalized(), gj = gravity_j.normalized();
  // The tilt that carries R_i_j g_j onto g_i, applied in frame i.
  const Eigen::Quaterniond tilt = Eigen::Quaterniond::FromTwoVectors(T_i_j.linear() * gj, gi);
  PoseGraphEdge e;
  e.i = i;
  e.j = j;
  e.type = "gravity";
  e.T_i_j = T_i_j;
  e.T_i_j.linear() = (tilt * Eigen::Quaterniond(T_i_j.linear())).normalized().toRotationMatrix();
  e.information.setZero();
  e.information.bottomRightCorner<3, 3>() = (Eigen::Matrix3d::Identity() - gj * gj.transpose()) / (sigma_rad * sigma_rad);
  return e;
}

void OptimiserOptions::Check() const {
  CheckSpecs(*this);  // every field's range is in Describe; nothing here involves two fields
}

namespace {

using PoseManifold = ceres::ProductManifold<ceres::EuclideanManifold<3>, ceres::EigenQuaternionManifold>;
using EdgeEnds = std::array<size_t, 2>;    // node indices of an edge's i and j
constexpr double kSwitchedOffBelow = 0.5;  // a switch below this counts as a rejected loop
// The continuation (see OptimisePoseGraph): loss-scale ratio between two solves, and iterations and
// relative cost change that end an intermediate solve (it only has to bring the loops into range).
constexpr double kAnnealFactor = 8;
constexpr int kStageIterations = 5;
constexpr double kStageFunctionTolerance = 1e-3;
// Levenberg-Marquardt starts nearly at Gauss-Newton (Ceres's default, 1e4, costs pose graphs started
// from odometry ~1.5x the iterations).
constexpr double kInitialTrustRegionRadius = 1e8;

// Switchable constraint: s * r with s in [0, 1] its own parameter (linear switch function).
class SwitchedRelativePoseError {
 public:
  explicit SwitchedRelativePoseError(const PoseGraphEdge& edge) : error_(edge.T_i_j, edge.information) {}

  template <typename T>
  bool operator()(const T* pose_i, const T* pose_j, const T* s, T* residual) const {
    if (!error_(pose_i, pose_j, residual)) return false;
    for (int k = 0; k < 6; ++k) residual[k] *= s[0];
    return true;
  }

  static ceres::CostFunction* Create(const PoseGraphEdge& edge) {
    return new ceres::AutoDiffCostFunction<SwitchedRelativePoseError, 6, 7, 7, 1>(new SwitchedRelativePoseError(edge));
  }

 private:
  RelativePoseError error_;
};

// The switch prior (1 - s) / sigma: a switch costs to turn off.
class SwitchPrior {
 public:
  explicit SwitchPrior(double sigma) : inv_sigma_(1.0 / sigma) {}

  template <typename T>
  bool operator()(const T* s, T* residual) const {
    residual[0] = (T(1) - s[0]) * T(inv_sigma_);
    return true;
  }

  static ceres::CostFunction* Create(double sigma) {
    return new ceres::AutoDiffCostFunction<SwitchPrior, 1, 1>(new SwitchPrior(sigma));
  }

 private:
  double inv_sigma_;
};

std::unique_ptr<ceres::LossFunction> MakeLoss(const std::string& loss, double scale) {
  if (loss == "huber") return std::make_unique<ceres::HuberLoss>(scale);
  if (loss == "cauchy") return std::make_unique<ceres::CauchyLoss>(scale);
  return nullptr;
}

size_t Find(std::vector<size_t>* parent, size_t k) {
  while ((*parent)[k] != k) k = (*parent)[k] = (*parent)[(*parent)[k]];
  return k;
}

// Nodes held constant: every fixed node, and the first node of each connected component (over the
// active edges) that has no fixed node, so that every component has its gauge fixed.
std::vector<char> AnchoredNodes(const PoseGraph& graph, const std::vector<EdgeEnds>& ends,
                                const std::vector<char>& active) {
  const size_t n = graph.nodes.size();
  std::vector<size_t> parent(n);
  std::iota(parent.begin(), parent.end(), size_t{0});
  for (size_t e = 0; e < ends.size(); ++e)
    if (active[e]) parent[Find(&parent, ends[e][0])] = Find(&parent, ends[e][1]);
  std::vector<char> anchored(n, 0), component_anchored(n, 0);
  for (size_t k = 0; k < n; ++k)
    if (graph.nodes[k].fixed) anchored[k] = component_anchored[Find(&parent, k)] = 1;
  for (size_t k = 0; k < n; ++k) {
    const size_t root = Find(&parent, k);
    if (!component_anchored[root]) anchored[k] = component_anchored[root] = 1;
  }
  return anchored;
}

double EdgeChi2(const PoseGraphEdge& edge, const PoseBlock& pose_i, const PoseBlock& pose_j) {
  Eigen::Matrix<double, 6, 1> r;
  RelativePoseError(edge.T_i_j, edge.information)(pose_i.data(), pose_j.data(), r.data());
  return r.squaredNorm();
}

// One Ceres problem over the graph: which edges take part, the loss scale on loop edges, switches or not.
struct Stage {
  std::vector<char> active;  // per edge
  double loss_scale = 1;
  bool switches = false;
  int max_iterations = 100;
  double function_tolerance = 1e-8;
};

// The evolving estimate (poses and switches) across the solves of one OptimisePoseGraph call.
class GraphSolver {
 public:
  GraphSolver(const OptimiserOptions& options, const PoseGraph& graph, ceres::SparseLinearAlgebraLibraryType library)
      : options_(options),
        graph_(graph),
        library_(library),
        switches_(graph.edges.size(), 1.0),
        moved_(graph.nodes.size(), 0) {
    const auto index = graph.IndexById();
    for (const PoseGraphEdge& e : graph.edges) {
      ends_.push_back({index.at(e.i), index.at(e.j)});
      has_loops_ = has_loops_ || e.type == "loop";
    }
    for (const PoseGraphNode& n : graph.nodes) poses_.push_back(ToPoseBlock(n.world_from_cam));
  }

  // Builds the stage's problem and solves it; with `cost` given, only evaluates the cost at the poses.
  ceres::Solver::Summary Solve(const Stage& stage, double* cost = nullptr) {
    const std::unique_ptr<ceres::LossFunction> loss = MakeLoss(options_.loss, stage.loss_scale);
    PoseManifold manifold;
    ceres::Problem::Options problem_options;
    problem_options.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    problem_options.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    ceres::Problem problem(problem_options);
    // Parameter blocks in node order (not edge order), so the problem's layout is the graph's.
    anchored_ = AnchoredNodes(graph_, ends_, stage.active);
    std::vector<char> used(graph_.nodes.size(), 0);
    for (size_t e = 0; e < ends_.size(); ++e)
      if (stage.active[e]) used[ends_[e][0]] = used[ends_[e][1]] = 1;
    for (size_t k = 0; k < poses_.size(); ++k) {
      if (!used[k]) continue;
      problem.AddParameterBlock(poses_[k].data(), 7, &manifold);
      if (anchored_[k]) problem.SetParameterBlockConstant(poses_[k].data());
    }
    for (size_t e = 0; e < ends_.size(); ++e) {
      if (!stage.active[e]) continue;
      const PoseGraphEdge& edge = graph_.edges[e];
      double* pose_i = poses_[ends_[e][0]].data();
      double* pose_j = poses_[ends_[e][1]].data();
      if (edge.type != "loop") {
        problem.AddResidualBlock(RelativePoseError::Create(edge.T_i_j, edge.information), nullptr, pose_i, pose_j);
      } else if (!stage.switches) {
        problem.AddResidualBlock(RelativePoseError::Create(edge.T_i_j, edge.information), loss.get(), pose_i, pose_j);
      } else {
        double* s = &switches_[e];
        problem.AddResidualBlock(SwitchedRelativePoseError::Create(edge), loss.get(), pose_i, pose_j, s);
        problem.AddResidualBlock(SwitchPrior::Create(options_.switch_prior_sigma), nullptr, s);
        problem.SetParameterLowerBound(s, 0, 0.0);
        problem.SetParameterUpperBound(s, 0, 1.0);
      }
    }
    ceres::Solver::Summary summary;
    if (cost) {
      problem.Evaluate(ceres::Problem::EvaluateOptions(), cost, nullptr, nullptr, nullptr);
      return summary;
    }
    ceres::Solver::Options solver_options;
    solver_options.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
    solver_options.sparse_linear_algebra_library_type = library_;
    if (stage.switches && has_loops_) {
      // Switches first: eliminating one couples only its edge's two poses, already coupled, so this
      // Schur-like order costs no fill; left to Ceres's block AMD the factorisation is ~1.5x slower.
      auto ordering = std::make_shared<ceres::ParameterBlockOrdering>();
      for (size_t e = 0; e < ends_.size(); ++e)
        if (stage.active[e] && graph_.edges[e].type == "loop") ordering->AddElementToGroup(&switches_[e], 0);
      for (size_t k = 0; k < poses_.size(); ++k)
        if (used[k] && !anchored_[k]) ordering->AddElementToGroup(poses_[k].data(), 1);
      solver_options.linear_solver_ordering = ordering;
    }
    solver_options.initial_trust_region_radius = kInitialTrustRegionRadius;
    solver_options.max_num_iterations = stage.max_iterations;
    solver_options.function_tolerance = stage.function_tolerance;
    // One thread, whatever run.threads allows: Ceres's evaluator adds per-thread partial costs in an order
    // set by scheduling, and the trust-region radius follows the cost ratio of every step, so with 2
    // threads the poses differ in the last bits from run to run (measured). The factorisation
    // (CHOLMOD) is single-threaded either way; the evaluation is ~10% of the time.
    solver_options.num_threads = 1;
    solver_options.logging_type = ceres::SILENT;
    ceres::Solve(solver_options, &problem, &summary);
    for (size_t k = 0; k < poses_.size(); ++k) moved_[k] = moved_[k] || (used[k] && !anchored_[k]);
    iterations_ += summary.num_successful_steps + summary.num_unsuccessful_steps;
    ++solves_;
    return summary;
  }

  // The largest chi of a loop edge at the current poses.
  double MaxLoopChi() const {
    double chi2 = 0;
    for (size_t e = 0; e < ends_.size(); ++e)
      if (graph_.edges[e].type == "loop") chi2 = std::max(chi2, Chi2(e));
    return std::sqrt(chi2);
  }

  // Each loop's switch at its optimum for the current poses, ignoring the loss: argmin_s s^2 chi2 +
  // (1 - s)^2 / sigma^2 = 1 / (1 + sigma^2 chi2), which is in (0, 1].
  void InitialiseSwitches() {
    const double var = options_.switch_prior_sigma * options_.switch_prior_sigma;
    for (size_t e = 0; e < ends_.size(); ++e)
      if (graph_.edges[e].type == "loop") switches_[e] = 1 / (1 + var * Chi2(e));
  }

  double Chi2(size_t e) const { return EdgeChi2(graph_.edges[e], poses_[ends_[e][0]], poses_[ends_[e][1]]); }
  const std::vector<double>& switches() const { return switches_; }
  int iterations() const { return iterations_; }
  int solves() const { return solves_; }

  // Writes the estimate into `graph`; nodes never free in a solve keep their exact input pose.
  void WritePoses(PoseGraph* graph) const {
    for (size_t k = 0; k < poses_.size(); ++k)
      if (moved_[k]) graph->nodes[k].world_from_cam = FromPoseBlock(poses_[k]);
  }

 private:
  const OptimiserOptions& options_;
  const PoseGraph& graph_;
  ceres::SparseLinearAlgebraLibraryType library_;
  std::vector<EdgeEnds> ends_;
  std::vector<PoseBlock> poses_;
  std::vector<double> switches_;
  std::vector<char> anchored_;  // of the last problem built
  std::vector<char> moved_;     // per node: free in some solve
  bool has_loops_ = false;
  int iterations_ = 0, solves_ = 0;
};

}  // namespace

OptimiserSummary OptimisePoseGraph(const OptimiserOptions& options, PoseGraph* graph) {
  options.Check();
  const auto start = std::chrono::steady_clock::now();
  const auto elapsed = [&] { return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(); };
  OptimiserSummary out;
  const std::string invalid = ValidatePoseGraph(*graph);
  if (!invalid.empty()) {
    out.message = "invalid pose graph: " + invalid;
    return out;
  }
  ceres::SparseLinearAlgebraLibraryType library = ceres::SUITE_SPARSE;
  std::string library_note;
  if (!ceres::IsSparseLinearAlgebraLibraryTypeAvailable(library)) {
    library =
        ceres::IsSparseLinearAlgebraLibraryTypeAvailable(ceres::EIGEN_SPARSE) ? ceres::EIGEN_SPARSE : ceres::CX_SPARSE;
    library_note = " (SuiteSparse unavailable in this Ceres build)";
  }
  const size_t num_edges = graph->edges.size();
  if (num_edges == 0) {
    out.ok = true;
    out.message = "no edges: nothing to optimise";
    out.seconds = elapsed();
    return out;
  }
  const bool switchable = options.outlier_rejection == "switchable";
  GraphSolver solver(options, *graph, library);
  // At loss_scale: the last solve of mode none. A start for the switches, or a solve to be re-judged by
  // pruning, may stop early (`loose`); prune ends with a full solve.
  Stage robust{std::vector<char>(num_edges, 1), options.loss_scale, false, options.max_iterations,
               options.function_tolerance};
  Stage loose = robust;
  loose.function_tolerance = std::max(kStageFunctionTolerance, options.function_tolerance);
  Stage switched = robust;
  switched.switches = true;
  solver.Solve(switchable ? switched : robust, &out.initial_cost);

  bool usable = true;
  ceres::Solver::Summary last;
  const auto run = [&](const Stage& stage) {
    last = solver.Solve(stage);
    usable = last.IsSolutionUsable();
  };
  // Graduated non-convexity (optimiser.h, step 1): start where every loop is in the loss's quadratic part.
  if (options.loss != "none") {
    Stage stage{robust.active, solver.MaxLoopChi(), false, kStageIterations, kStageFunctionTolerance};
    for (; usable && stage.loss_scale > kAnnealFactor * options.loss_scale; stage.loss_scale /= kAnnealFactor)
      run(stage);
  }
  if (usable) run(options.outlier_rejection == "none" ? robust : loose);
  // Switchable: the switches start at their optimum for the robust solution's poses.
  if (usable && switchable) {
    solver.InitialiseSwitches();
    run(switched);
  }
  // Prune: drop the kept loop edges whose chi2 is above prune_chi2 and re-optimise, until none is.
  if (options.outlier_rejection == "prune") {
    for (int round = 0; usable && round < options.prune_rounds; ++round) {
      bool dropped = false;
      for (size_t e = 0; e < num_edges; ++e)
        if (loose.active[e] && graph->edges[e].type == "loop" && solver.Chi2(e) > options.prune_chi2)
          loose.active[e] = 0, dropped = true;
      if (!dropped) break;
      run(loose);
    }
    robust.active = loose.active;
    if (usable) run(robust);
  }
  out.iterations = solver.iterations();
  out.solves = solver.solves();
  out.solver_report = last.FullReport();
  if (!usable) {
    out.message = fmt::format("Ceres failed: {}; poses left unchanged", last.message);
    out.seconds = elapsed();
    return out;
  }
  out.final_cost = last.final_cost;
  solver.WritePoses(graph);
  out.edge_weights.assign(num_edges, 1.0);
  out.edge_chi2.resize(num_edges);
  for (size_t e = 0; e < num_edges; ++e) {
    out.edge_chi2[e] = solver.Chi2(e);
    if (graph->edges[e].type != "loop") continue;
    if (options.outlier_rejection == "switchable") out.edge_weights[e] = solver.switches()[e];
    if (options.outlier_rejection == "prune") out.edge_weights[e] = robust.active[e] ? 1.0 : 0.0;
    if (options.outlier_rejection != "none" && out.edge_weights[e] < kSwitchedOffBelow) out.pruned_edges.push_back(e);
  }
  out.ok = true;
  out.message = fmt::format(
      "{}: {}; {} iterations in {} solve(s), cost {:.6g} -> {:.6g}, {} loop edge(s) rejected; "
      "SPARSE_NORMAL_CHOLESKY on {}{}",
      ceres::TerminationTypeToString(last.termination_type), last.message, out.iterations, out.solves, out.initial_cost,
      out.final_cost, out.pruned_edges.size(), ceres::SparseLinearAlgebraLibraryTypeToString(library), library_note);
  out.seconds = elapsed();
  return out;
}

Eigen::Matrix<double, 6, 1> RelativePoseResidual(const Eigen::Isometry3d& world_from_i,
                                                 const Eigen::Isometry3d& world_from_j, const PoseGraphEdge& edge) {
  Eigen::Matrix<double, 6, 1> r;
  RelativePoseError(edge.T_i_j, edge.information)(ToPoseBlock(world_from_i).data(), ToPoseBlock(world_from_j).data(),
                                                  r.data());
  return r;
}

Eigen::Matrix<double, 6, 12> RelativePoseJacobian(const Eigen::Isometry3d& world_from_i,
                                                  const Eigen::Isometry3d& world_from_j, const PoseGraphEdge& edge) {
  const std::unique_ptr<ceres::CostFunction> cost(RelativePoseError::Create(edge.T_i_j, edge.information));
  const PoseBlock pi = ToPoseBlock(world_from_i), pj = ToPoseBlock(world_from_j);
  const double* parameters[2] = {pi.data(), pj.data()};
  Eigen::Matrix<double, 6, 7, Eigen::RowMajor> ambient_i, ambient_j;
  double* jacobians[2] = {ambient_i.data(), ambient_j.data()};
  Eigen::Matrix<double, 6, 1> r;
  cost->Evaluate(parameters, r.data(), jacobians);
  const PoseManifold manifold;
  Eigen::Matrix<double, 7, 6, Eigen::RowMajor> plus_i, plus_j;
  manifold.PlusJacobian(pi.data(), plus_i.data());
  manifold.PlusJacobian(pj.data(), plus_j.data());
  Eigen::Matrix<double, 6, 12> J;
  J << ambient_i * plus_i, ambient_j * plus_j;
  return J;
}

}  // namespace recon
