// 3D registration and the 2D/3D combination on real TUM data (issue: 3D registration, "must show").
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>

#include "tests/e2e/e2e_support.h"

namespace recon::test {
namespace {

std::filesystem::path Cabinet() { return SourceDir() / "sample_data" / "rgbd_dataset_freiburg3_cabinet_keyframes"; }
std::filesystem::path Teddy() { return SharedDataDir() / "rgbd_dataset_freiburg3_teddy_200frames"; }

// The odometry's ATE (before loop closure and optimisation).
double OdometryAte(const nlohmann::json& run) {
  const auto& m = run.contains("metrics_odometry") ? run["metrics_odometry"] : run["metrics"];
  return m["ate_m"]["rmse"].get<double>();
}

nlohmann::json RunMode(const std::filesystem::path& session, const std::filesystem::path& work, const std::string& name,
                       const std::vector<std::string>& sets) {
  std::vector<std::string> args = {"run", session.string(), "--work", work.string(), "--name", name, "-q"};
  for (const std::string& s : sets) {
    args.push_back("--set");
    args.push_back(s);
  }
  const CommandResult r = Recon(args);
  EXPECT_EQ(r.exit_code, 0) << r.err;
  return RunJson(work, name);
}

TEST(Registration3dTest, CabinetConsecutivePairsWithinFiveCentimetresAndThreeDegrees) {
  TempDir work;
  std::map<std::string, double> rate;
  for (const std::string mode : {"3d", "2d", "combined"}) {
    const auto run = RunMode(Cabinet(), work.path(), mode, {"registration.mode=" + mode});
    ASSERT_TRUE(run.contains("metrics")) << mode;
    rate[mode] = run["metrics"]["pairs"]["selected"]["within_rate"].get<double>();
    RecordProperty("within_rate_" + mode, std::to_string(rate[mode]));
    std::printf("cabinet %-8s: %.1f%% of consecutive pairs within 5 cm / 3 deg, odometry ATE %.4f m\n", mode.c_str(),
                100 * rate[mode], OdometryAte(run));
  }
  EXPECT_GE(rate["3d"], 0.90);
  EXPECT_GE(rate["combined"], 0.90);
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

}  // namespace
}  // namespace recon::test
