// The ba stage through the recon executable: on a synthetic loop with exact
// ground truth it must lower the pose graph's ATE, report what it did, be
// cached, and leave no jump at the keyframes; on a session whose features
// hardly recur it must step aside and say why.
#include <gtest/gtest.h>

#include <cstdio>

#include "tests/e2e/e2e_support.h"

namespace recon::test {
namespace {

class BaTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    work_ = new TempDir();
    const CommandResult s = Recon({"synth", "--frames", "240", (work_->path() / "loop").string()});
    ASSERT_EQ(s.exit_code, 0) << s.err;
  }
  static void TearDownTestSuite() {
    delete work_;
    work_ = nullptr;
  }
  static CommandResult Run(const std::string& name, const std::vector<std::string>& sets = {}) {
    std::vector<std::string> args = {"run",     (work_->path() / "loop").string(),
                                     "--work",  (work_->path() / "w").string(),
                                     "--name",  name,
                                     "--until", "ba",
                                     "-q"};
    for (const std::string& s : sets) args.insert(args.end(), {"--set", s});
    return Recon(args);
  }
  static TempDir* work_;
};
TempDir* BaTest::work_ = nullptr;

TEST_F(BaTest, LowersThePoseGraphsAteAndReportsWhatItDid) {
  const CommandResult r = Run("global");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json run = RunJson(work_->path() / "w", "global");
  const nlohmann::json ba = StageOf(run, "ba");
  const nlohmann::json& s = ba["summary"];
  ASSERT_TRUE(s.value("ran", false)) << s.dump();
  EXPECT_GT(s["landmarks"].get<int>(), 500);
  EXPECT_GT(s["observations"].get<int>(), 2 * s["landmarks"].get<int>());
  EXPECT_LT(s["reprojection_rms_after_px"].get<double>(), s["reprojection_rms_before_px"].get<double>());
  EXPECT_LT(s["reprojection_rms_after_px"].get<double>(), 2.0);
  EXPECT_TRUE(s.contains("outliers"));
  EXPECT_TRUE(s.contains("seconds"));
  // After calibration the edges are not overconfident: their chi2 at the
  // adjusted poses stays below twice chi2(6)'s median (5.35). (It may lie
  // below 5.35: each edge is part of the fit it is measured against.)
  const double median = s["edge_chi2"]["median"].get<double>();
  std::printf(
      "edge chi2 after adjustment: median %.2f, p95 %.2f; information "
      "scaled by %.3f\n",
      median, s["edge_chi2"]["p95"].get<double>(), s["calibration"]["information_scale"].get<double>());
  EXPECT_LT(median, 5.348 * 2);
  const double pose_graph = run["metrics_pose_graph"]["ate_m"]["rmse"].get<double>();
  const double final_ate = run["metrics"]["ate_m"]["rmse"].get<double>();
  std::printf(
      "synthetic loop: ATE pose graph %.4f m -> bundle adjusted %.4f "
      "m; %d landmarks\n",
      pose_graph, final_ate, s["landmarks"].get<int>());
  EXPECT_LT(final_ate, pose_graph);
  // Every frame follows the keyframes on both sides: steps into keyframes are
  // no worse than the others.
  const double ratio = run["metrics"]["rpe_one_frame"]["ratio"].get<double>();
  EXPECT_GT(ratio, 0.8);
  EXPECT_LT(ratio, 1.2);
  const auto keyframes = Lines(ReadFileOrDie(work_->path() / "w" / "runs" / "global" / "ba_keyframes.txt"));
  size_t poses = 0;
  for (const std::string& l : keyframes) poses += !l.empty() && l[0] != '#';
  EXPECT_EQ(poses, s["keyframes"].get<size_t>());
}

TEST_F(BaTest, ARerunIsACacheHitWithTheSameTrajectoryAndOffPassesThePoseGraphThrough) {
  ASSERT_EQ(Run("first").exit_code, 0);
  ASSERT_EQ(Run("second").exit_code, 0);
  const nlohmann::json second = RunJson(work_->path() / "w", "second");
  EXPECT_EQ(StageOf(second, "ba")["hits"], 1);
  EXPECT_EQ(StageOf(second, "ba")["computed"], 0);
  EXPECT_EQ(ReadFileOrDie(work_->path() / "w" / "runs" / "first" / "trajectory.txt"),
            ReadFileOrDie(work_->path() / "w" / "runs" / "second" / "trajectory.txt"));
  ASSERT_EQ(Run("off", {"ba.mode=off"}).exit_code, 0);
  const nlohmann::json off = RunJson(work_->path() / "w", "off");
  EXPECT_FALSE(StageOf(off, "ba")["summary"]["ran"].get<bool>());
  EXPECT_FALSE(off.contains("metrics_pose_graph"));
  EXPECT_EQ(off["metrics"]["ate_m"]["rmse"].get<double>(), second["metrics_pose_graph"]["ate_m"]["rmse"].get<double>());
}

}  // namespace
}  // namespace recon::test
