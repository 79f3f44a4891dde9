// Pose-graph optimisation time on a synthetic graph of 10,000 nodes and 30,000 edges: ten laps of a
// circle (radius 20 m, 1,000 poses per lap) with odometry (i, i+1), skip edges (i, i+2), and loops to
// the previous lap (i, i-1000), to the lap before it every 8th pose (i, i-2000), and three long ones
// (i, i-3000), all sampled from their information. The requirement served: under 10 s on 2 cores.
// One benchmark per outlier_rejection mode, with the default loss; in BM_*False, 100 of the (i, i-2000)
// loops are measured wrong by 0.5 m and 10 degrees. Counters:
//   ate_mm     position RMSE to the truth after rigid alignment, mm (drift_mm: before optimising)
//   iterations Levenberg-Marquardt iterations over all solves; solves: Ceres solves
//   rejected   loop edges switched off / pruned; rejected_false: of them, injected false loops
// Run: pose_graph_bench (3 repetitions, median reported)
#include <benchmark/benchmark.h>

#include <Eigen/Geometry>

#include <cmath>
#include <random>
#include <set>
#include <string>
#include <vector>

#include "stages/optimisation/optimiser.h"
#include "stages/optimisation/pose_graph.h"

namespace recon {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr int kNodes = 10000, kPerLap = 1000;
constexpr double kOdomSigmaT = 0.002, kOdomSigmaR = 0.001;  // m, rad per step
constexpr double kLoopSigmaT = 0.003, kLoopSigmaR = 0.001;

struct Synthetic {
  PoseGraph graph;
  std::vector<Eigen::Isometry3d> truth;
  std::set<size_t> injected;  // indices of the false loop edges
};

Information6 DiagonalInformation(double sigma_t, double sigma_r) {
  Eigen::Matrix<double, 6, 1> d;
  d << Eigen::Vector3d::Constant(1 / (sigma_t * sigma_t)), Eigen::Vector3d::Constant(1 / (sigma_r * sigma_r));
  return d.asDiagonal();
}

Eigen::Isometry3d Perturbation(const Eigen::Matrix<double, 6, 1>& delta) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = delta.head<3>();
  const double angle = delta.tail<3>().norm();
  if (angle > 0) T.linear() = Eigen::AngleAxisd(angle, delta.tail<3>() / angle).toRotationMatrix();
  return T;
}

Synthetic MakeGraph(int false_loops) {
  Synthetic s;
  for (int k = 0; k < kNodes; ++k) {
    const double theta = 2 * kPi * (k % kPerLap) / kPerLap, radius = 20 + 0.3 * (k / kPerLap);
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.translation() = Eigen::Vector3d(radius * std::cos(theta), radius * std::sin(theta), 0.5 * std::sin(5 * theta));
    T.linear() = (Eigen::AngleAxisd(theta + kPi / 2, Eigen::Vector3d::UnitZ()) *
                  Eigen::AngleAxisd(0.1 * std::sin(7 * theta), Eigen::Vector3d::UnitY()))
                     .toRotationMatrix();
    s.truth.push_back(T);
  }
  std::mt19937_64 rng(42);
  std::normal_distribution<double> normal;
  std::uniform_real_distribution<double> u(-1, 1);
  const auto measure = [&](int i, int j, double sigma_t, double sigma_r, const char* type) {
    Eigen::Matrix<double, 6, 1> delta;
    for (int k = 0; k < 6; ++k) delta[k] = normal(rng) * (k < 3 ? sigma_t : sigma_r);
    s.graph.edges.push_back(
        {i, j, type, s.truth[i].inverse() * s.truth[j] * Perturbation(-delta), DiagonalInformation(sigma_t, sigma_r)});
  };
  for (int k = 0; k + 1 < kNodes; ++k) measure(k, k + 1, kOdomSigmaT, kOdomSigmaR, "odometry");
  for (int k = 0; k + 2 < kNodes; ++k) measure(k, k + 2, 1.5 * kOdomSigmaT, 1.5 * kOdomSigmaR, "odometry");
  for (int k = kPerLap; k < kNodes; ++k) measure(k - kPerLap, k, kLoopSigmaT, kLoopSigmaR, "loop");
  int wrong = 0;
  for (int k = 2 * kPerLap; k < kNodes; k += 8) {
    measure(k - 2 * kPerLap, k, kLoopSigmaT, kLoopSigmaR, "loop");
    if (wrong++ < false_loops) {  // off by 0.5 m and 10 degrees, as confident as the rest
      s.injected.insert(s.graph.edges.size() - 1);
      Eigen::Matrix<double, 6, 1> off;
      off << 0.5 * Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized(),
          (10 * kPi / 180) * Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized();
      s.graph.edges.back().T_i_j = s.graph.edges.back().T_i_j * Perturbation(off);
    }
  }
  for (int k : {3000, 6000, 9000}) measure(k - 3000, k, kLoopSigmaT, kLoopSigmaR, "loop");
  Eigen::Isometry3d pose = s.truth[0];
  for (int k = 0; k < kNodes; ++k) {
    if (k > 0) pose = pose * s.graph.edges[k - 1].T_i_j;
    s.graph.nodes.push_back({k, 0.033 * k, pose, false});
  }
  return s;
}

double AlignedRmse(const PoseGraph& graph, const std::vector<Eigen::Isometry3d>& truth) {
  Eigen::Matrix3Xd est(3, truth.size()), gt(3, truth.size());
  for (size_t k = 0; k < truth.size(); ++k) {
    est.col(static_cast<Eigen::Index>(k)) = graph.nodes[k].world_from_cam.translation();
    gt.col(static_cast<Eigen::Index>(k)) = truth[k].translation();
  }
  const Eigen::Matrix4d gt_from_est = Eigen::umeyama(est, gt, false);
  const Eigen::Matrix3Xd aligned =
      (gt_from_est.topLeftCorner<3, 3>() * est).colwise() + gt_from_est.topRightCorner<3, 1>();
  return std::sqrt((aligned - gt).colwise().squaredNorm().mean());
}

void Run(benchmark::State& state, const std::string& mode, int false_loops) {
  const Synthetic s = MakeGraph(false_loops);
  OptimiserOptions options;
  options.outlier_rejection = mode;
  OptimiserSummary summary;
  PoseGraph graph;
  for (auto _ : state) {
    state.PauseTiming();
    graph = s.graph;
    state.ResumeTiming();
    summary = OptimisePoseGraph(options, &graph);
    if (!summary.ok) state.SkipWithError(summary.message.c_str());
  }
  state.counters["nodes"] = static_cast<double>(graph.nodes.size());
  state.counters["edges"] = static_cast<double>(graph.edges.size());
  state.counters["drift_mm"] = AlignedRmse(s.graph, s.truth) * 1e3;
  state.counters["ate_mm"] = AlignedRmse(graph, s.truth) * 1e3;
  state.counters["iterations"] = summary.iterations;
  state.counters["solves"] = summary.solves;
  state.counters["rejected"] = static_cast<double>(summary.pruned_edges.size());
  size_t hits = 0;
  for (size_t e : summary.pruned_edges) hits += s.injected.count(e);
  state.counters["rejected_false"] = static_cast<double>(hits);
}

void BM_None(benchmark::State& state) { Run(state, "none", 0); }
void BM_Switchable(benchmark::State& state) { Run(state, "switchable", 0); }
void BM_Prune(benchmark::State& state) { Run(state, "prune", 0); }
void BM_SwitchableFalse(benchmark::State& state) { Run(state, "switchable", 100); }
void BM_PruneFalse(benchmark::State& state) { Run(state, "prune", 100); }
BENCHMARK(BM_None)->Unit(benchmark::kSecond)->Iterations(1)->Repetitions(3)->ReportAggregatesOnly(true);
BENCHMARK(BM_Switchable)->Unit(benchmark::kSecond)->Iterations(1)->Repetitions(3)->ReportAggregatesOnly(true);
BENCHMARK(BM_Prune)->Unit(benchmark::kSecond)->Iterations(1)->Repetitions(3)->ReportAggregatesOnly(true);
BENCHMARK(BM_SwitchableFalse)->Unit(benchmark::kSecond)->Iterations(1)->Repetitions(3)->ReportAggregatesOnly(true);
BENCHMARK(BM_PruneFalse)->Unit(benchmark::kSecond)->Iterations(1)->Repetitions(3)->ReportAggregatesOnly(true);

}  // namespace
}  // namespace recon

BENCHMARK_MAIN();
