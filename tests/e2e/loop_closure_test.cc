// Loop closure and pose-graph optimisation through the recon executable (issue: loop closure and
// optimisation, "must show").
#include <gtest/gtest.h>

#include <cstdio>
#include <random>

#include "pipeline/core/trajectory_io.h"
#include "pipeline/eval/trajectory_metrics.h"
#include "pipeline/manifest/run_manifest.h"
#include "stages/optimisation/optimiser.h"
#include "stages/optimisation/pose_graph.h"
#include "tests/e2e/e2e_support.h"

namespace recon::test {
namespace {

TEST(LoopClosureTest, CabinetLoopFromTheEndToTheStartIsFoundAndImprovesTheTrajectory) {
  TempDir work;
  const auto cabinet = SourceDir() / "sample_data" / "rgbd_dataset_freiburg3_cabinet_keyframes";
  const CommandResult r = Recon({"run", cabinet.string(), "--work", work.path().string(), "--name", "cab", "-q"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto run = RunJson(work.path(), "cab");
  const auto loops = nlohmann::json::parse(ReadFileOrDie(work.path() / "runs" / "cab" / "loops.json"));
  int end_to_start = 0;
  for (const auto& l : loops["loops"])
    if (l["i"].get<int>() <= 5 && l["j"].get<int>() >= 50) ++end_to_start;
  EXPECT_GT(end_to_start, 0) << "no verified loop between the last and the first keyframes";
  const double odometry = run["metrics_odometry"]["ate_m"]["rmse"].get<double>();
  const double optimised = run["metrics"]["ate_m"]["rmse"].get<double>();
  std::printf("cabinet: %d end-to-start loops of %zu, ATE odometry %.4f m -> optimised %.4f m\n", end_to_start,
              loops["loops"].size(), odometry, optimised);
  RecordProperty("ate_odometry", std::to_string(odometry));
  RecordProperty("ate_optimised", std::to_string(optimised));
  EXPECT_LE(optimised, 0.05);
  EXPECT_LT(optimised, odometry);
  // Cabinet's ORB features hardly recur between keyframes (its 2D registration mostly fails): the bundle
  // adjustment must step aside and say so rather than move the keyframes on a few landmarks.
  const nlohmann::json ba = StageOf(run, "ba")["summary"];
  EXPECT_FALSE(ba["ran"].get<bool>()) << ba.dump();
  EXPECT_NE(ba["reason"].get<std::string>().find("ba.min_observations"), std::string::npos);
}

// ATE of the graph's nodes against the ground truth at the node times.
double NodeAte(const PoseGraph& g, const std::vector<StampedPose>& gt) {
  std::vector<StampedPose> est;
  for (const PoseGraphNode& n : g.nodes) est.push_back({n.t, n.world_from_cam});
  return EvaluateTrajectory(gt, est, EvalOptions()).ate_m.rmse;
}

// Wrong loops with high information, injected into the session's own graph (before optimisation):
// the optimiser must keep the clean result and reject exactly the injected edges.
void InjectedFalseLoopsAreRejected(const std::filesystem::path& run_dir, const std::filesystem::path& session) {
  const PoseGraph initial = ReadG2o(ReadFileOrDie(run_dir / "pose_graph_initial.g2o"), "pose_graph_initial.g2o");
  const auto gt = ReadTumTrajectory(session / "groundtruth.txt");
  ASSERT_GT(initial.nodes.size(), 20u);
  for (const std::string mode : {"switchable", "prune"}) {
    OptimiserOptions options;
    options.outlier_rejection = mode;
    PoseGraph clean = initial;
    ASSERT_TRUE(OptimisePoseGraph(options, &clean).ok);
    const double clean_ate = NodeAte(clean, gt);
    for (int injected : {20, 50}) {
      PoseGraph g = initial;
      const size_t first_false = g.edges.size();
      std::mt19937 rng(static_cast<unsigned>(injected));
      std::uniform_int_distribution<size_t> node(0, g.nodes.size() - 1);
      std::uniform_real_distribution<double> offset(-1.0, 1.0);
      Information6 strong = Information6::Identity() * 1e4;
      for (int k = 0; k < injected; ++k) {
        size_t a = node(rng), b = node(rng);
        while (b == a || (a > b ? a - b : b - a) < 5) b = node(rng);
        PoseGraphEdge e;
        e.i = g.nodes[std::min(a, b)].id;
        e.j = g.nodes[std::max(a, b)].id;
        e.type = "loop";
        // The true relative pose moved by 0.3-1 m and 5-30 degrees: a confident, wrong loop.
        const Eigen::Isometry3d truth = g.nodes[std::min(a, b)].world_from_cam.inverse() * g.nodes[std::max(a, b)].world_from_cam;
        Eigen::Isometry3d wrong = Eigen::Isometry3d::Identity();
        wrong.translation() = Eigen::Vector3d(offset(rng), offset(rng), offset(rng)).normalized() * (0.3 + 0.7 * std::abs(offset(rng)));
        wrong.linear() = Eigen::AngleAxisd((5 + 25 * std::abs(offset(rng))) * M_PI / 180,
                                           Eigen::Vector3d(offset(rng), offset(rng), offset(rng)).normalized())
                             .toRotationMatrix();
        e.T_i_j = truth * wrong;
        e.information = strong;
        g.edges.push_back(e);
      }
      const OptimiserSummary s = OptimisePoseGraph(options, &g);
      ASSERT_TRUE(s.ok) << s.message;
      size_t true_positive = 0;
      for (size_t idx : s.pruned_edges) true_positive += idx >= first_false;
      const double precision = s.pruned_edges.empty() ? 0 : static_cast<double>(true_positive) / s.pruned_edges.size();
      const double recall = static_cast<double>(true_positive) / injected;
      const double ate = NodeAte(g, gt);
      std::printf("%s, %d false loops: ATE %.4f m (clean %.4f m), precision %.3f, recall %.3f\n", mode.c_str(), injected,
                  ate, clean_ate, precision, recall);
      ::testing::Test::RecordProperty(mode + "_" + std::to_string(injected) + "_precision", std::to_string(precision));
      ::testing::Test::RecordProperty(mode + "_" + std::to_string(injected) + "_recall", std::to_string(recall));
      EXPECT_LE(ate, clean_ate * 1.2 + 1e-3) << mode << " " << injected;
      EXPECT_GE(recall, 0.95) << mode << " " << injected;
      EXPECT_GE(precision, 0.9) << mode << " " << injected;
    }
  }
}

class SyntheticLoopTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir("recon-loop");
    ASSERT_EQ(Recon({"synth", (dir_->path() / "loop").string(), "--frames", "301", "--seed", "5"}).exit_code, 0);
    const CommandResult r =
        Recon({"run", (dir_->path() / "loop").string(), "--work", (dir_->path() / "work").string(), "-q"});
    ASSERT_EQ(r.exit_code, 0) << r.err;
  }
  static void TearDownTestSuite() { delete dir_; }
  static std::filesystem::path RunDir() { return dir_->path() / "work" / "runs" / "loop"; }
  static TempDir* dir_;
};
TempDir* SyntheticLoopTest::dir_ = nullptr;

// One test, so that the 301-frame session is generated and run once (CTest starts a process per test).
TEST_F(SyntheticLoopTest, OptimisedAteBelowTwoCentimetresAndInjectedFalseLoopsAreRejected) {
  const RunManifest run = ReadRunManifest(RunDir());
  const double optimised = run.metrics.at("ate_m").at("rmse").get<double>();
  const StageRecord* optimisation = run.Stage("optimisation");
  ASSERT_NE(optimisation, nullptr);
  const int loop_edges = optimisation->summary.at("loop_edges").get<int>();
  std::printf("synthetic loop: ATE odometry %.4f m -> optimised %.4f m, %d loop edges\n",
              run.metrics_odometry.at("ate_m").at("rmse").get<double>(), optimised, loop_edges);
  EXPECT_GT(loop_edges, 0);
  EXPECT_LE(optimised, 0.02);
  SCOPED_TRACE("false loops injected into the session's own graph");
  InjectedFalseLoopsAreRejected(RunDir(), dir_->path() / "loop");
}

}  // namespace
}  // namespace recon::test
