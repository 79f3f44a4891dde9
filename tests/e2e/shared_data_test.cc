// The end-to-end tests on ../shared beside the checkout (label "shared"; registered only when it is
// there): fr3/teddy through the whole pipeline, and `recon eval` against the independent evaluator
// trajeval.py.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <random>

#include "pipeline/core/trajectory_io.h"
#include "tests/e2e/e2e_support.h"
#include "tests/e2e/tum_modes.h"

namespace recon::test {
namespace {

std::filesystem::path Teddy() { return SharedDataDir() / "rgbd_dataset_freiburg3_teddy_200frames"; }

TEST(CliTest, EvalAgreesWithTheIndependentEvaluator) {
  TempDir dir;
  // Ground truth: the real fr1/desk trajectory; estimate: every third pose, rigidly moved, with
  // noise and a little time jitter.
  const auto gt = ReadTumTrajectory(DeskSession() / "groundtruth.txt");
  std::mt19937 rng(7);
  std::normal_distribution<double> noise(0.0, 0.01);
  std::uniform_real_distribution<double> jitter(-0.004, 0.004);
  Eigen::Isometry3d offset = Eigen::Isometry3d::Identity();
  offset.linear() = Eigen::AngleAxisd(0.3, Eigen::Vector3d(0.2, 1, 0.1).normalized()).toRotationMatrix();
  offset.translation() = Eigen::Vector3d(0.5, -1, 2);
  std::vector<StampedPose> est;
  for (size_t i = 0; i < gt.size(); i += 3) {
    StampedPose p = gt[i];
    p.t += jitter(rng);
    p.world_from_cam = offset * p.world_from_cam;
    p.world_from_cam.translation() += Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
    p.world_from_cam.rotate(Eigen::AngleAxisd(noise(rng), Eigen::Vector3d::UnitZ()));
    est.push_back(p);
  }
  std::ofstream(dir / "est.txt") << FormatTumTrajectory(est);
  const std::string gt_file = (DeskSession() / "groundtruth.txt").string();
  const std::string trajeval = TrajevalScript().string();
  for (const std::vector<std::string>& extra : {std::vector<std::string>{}, {"--sim3"}, {"--rpe-delta", "0.5"}}) {
    std::vector<std::string> ours = {"eval", gt_file, (dir / "est.txt").string(), "--json"};
    std::vector<std::string> ref = {"/usr/bin/python3", trajeval, gt_file, (dir / "est.txt").string(), "--json"};
    ours.insert(ours.end(), extra.begin(), extra.end());
    ref.insert(ref.end(), extra.begin(), extra.end());
    const CommandResult a = Recon(ours);
    const CommandResult b = RunCommand(ref);
    ASSERT_EQ(a.exit_code, 0) << a.err;
    ASSERT_EQ(b.exit_code, 0) << b.err;
    const auto ja = nlohmann::json::parse(a.out), jb = nlohmann::json::parse(b.out);
    EXPECT_EQ(ja["associated"], jb["associated"]);
    EXPECT_NEAR(ja["scale"].get<double>(), jb["scale"].get<double>(), 1e-9);
    for (const char* group : {"ate_m", "rpe_trans_m", "rpe_rot_deg"})
      for (const char* stat : {"rmse", "mean", "median", "std", "min", "max"})
        EXPECT_NEAR(ja[group][stat].get<double>(), jb[group][stat].get<double>(), 1e-6) << group << "." << stat;
    EXPECT_GT(ja["ate_m"]["rmse"].get<double>(), 0.005) << "the perturbation must show";
  }
}

TEST(OdometryTest, TeddyTwoHundredFramesAteBelowFiveCentimetresWithNoFailedPair) {
  const auto teddy = Teddy();
  TempDir work;
  const CommandResult r = Recon({"run", teddy.string(), "--work", work.path().string(), "-q", "--name", "teddy"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto run = RunJson(work.path(), "teddy");
  const auto reg = StageOf(run, "registration");
  EXPECT_EQ(reg["summary"]["consecutive_failed"], 0) << reg["failures"].dump();
  EXPECT_EQ(reg["summary"]["broken"], 0);
  ASSERT_TRUE(run.contains("metrics"));
  const double ate = run["metrics"]["ate_m"]["rmse"].get<double>();
  RecordProperty("ate_rmse_m", std::to_string(ate));
  EXPECT_LE(ate, 0.05);
  EXPECT_GE(run["metrics"]["associated"].get<int>(), 185);  // 193 frame pairs, the first 4 before the GT starts
}

TEST(Registration3dTest, TeddyCombinedOdometryAteBelowThreeCentimetresAndBelow2d) {
  // One run's ATE depends on the RANSAC draws (2D alone: 0.017-0.033 m over 8 seeds), so the modes
  // are compared by their median over three seeds.
  TempDir work;
  std::vector<double> ate_2d, ate_combined;
  for (int seed = 0; seed < 3; ++seed) {
    const std::string s = "registration.seed=" + std::to_string(seed);
    const auto two_d = RunMode(Teddy(), work.path(), "teddy_2d_" + std::to_string(seed), {"registration.mode=2d", s});
    const auto combined =
        RunMode(Teddy(), work.path(), "teddy_combined_" + std::to_string(seed), {"registration.mode=combined", s});
    ate_2d.push_back(OdometryAte(two_d));
    ate_combined.push_back(OdometryAte(combined));
    std::printf("teddy ATE, seed %d: 2d %.4f m, combined %.4f m (2d variance factor %.1f)\n", seed, ate_2d.back(),
                ate_combined.back(),
                StageOf(combined, "registration")["summary"]["calibration_2d"]["variance_factor_2d"].get<double>());
    EXPECT_LE(ate_combined.back(), 0.03) << "seed " << seed;
    EXPECT_EQ(StageOf(combined, "registration")["summary"]["broken"], 0) << "seed " << seed;
    // Teddy's agreeing pairs show 2D's claimed covariance too small and no bias between the paths.
    EXPECT_GT(StageOf(combined, "registration")["summary"]["calibration_2d"]["variance_factor_2d"].get<double>(), 1.0);
  }
  std::sort(ate_2d.begin(), ate_2d.end());
  std::sort(ate_combined.begin(), ate_combined.end());
  RecordProperty("ate_2d_median", std::to_string(ate_2d[1]));
  RecordProperty("ate_combined_median", std::to_string(ate_combined[1]));
  EXPECT_LT(ate_combined[1], ate_2d[1]);
}

TEST(Registration3dTest, TeddyColouredAndPointToPlaneIcpRelativePoseErrors) {
  TempDir work;
  std::map<std::string, nlohmann::json> pairs;
  for (const std::string method : {"point_to_plane", "coloured"}) {
    const auto run = RunMode(Teddy(), work.path(), method, {"registration.mode=combined", "icp.method=" + method});
    pairs[method] = run["metrics"]["pairs"]["3d"];
    std::printf("teddy ICP %-14s: relative pose RMSE %.4f m / %.3f deg over %zu pairs (%.1f%% within 5 cm / 3 deg)\n",
                method.c_str(), pairs[method]["translation_rmse_m"].get<double>(),
                pairs[method]["rotation_rmse_deg"].get<double>(), pairs[method]["evaluated"].get<size_t>(),
                100 * pairs[method]["within_rate"].get<double>());
    RecordProperty("icp_" + method + "_translation_rmse_m", pairs[method]["translation_rmse_m"].dump());
  }
  for (const auto& [method, p] : pairs) {
    EXPECT_GE(p["evaluated"].get<int>(), 185) << method;
    EXPECT_LT(p["translation_rmse_m"].get<double>(), 0.02) << method;
    EXPECT_LT(p["rotation_rmse_deg"].get<double>(), 1.0) << method;
  }
}

// What fusion means on teddy (no IMU there): measured, combined is the best of all (0.0176 m against
// 2D 0.0225 and 3D 0.0199).
TEST(ImuFusionTest, TeddyTwoDThreeDAndFused) { ExpectFusedNearTheBestSingleMode(Teddy()); }

}  // namespace
}  // namespace recon::test
