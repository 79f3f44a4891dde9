#include "tests/e2e/tum_modes.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <map>

#include "tests/e2e/e2e_support.h"

namespace recon::test {

nlohmann::json RunMode(const std::filesystem::path& session, const std::filesystem::path& work, const std::string& name,
                       const std::vector<std::string>& sets, const std::string& until) {
  std::vector<std::string> args = {"run", session.string(), "--work", work.string(), "--name", name, "-q"};
  if (!until.empty()) args.insert(args.end(), {"--until", until});
  for (const std::string& s : sets) args.insert(args.end(), {"--set", s});
  const CommandResult r = Recon(args);
  EXPECT_EQ(r.exit_code, 0) << r.err;
  if (r.exit_code != 0) return nlohmann::json::object();
  return RunJson(work, name);
}

double OdometryAte(const nlohmann::json& run) {
  const auto& m = run.contains("metrics_odometry") ? run["metrics_odometry"] : run["metrics"];
  return m["ate_m"]["rmse"].get<double>();
}

void ExpectFusedNearTheBestSingleMode(const std::filesystem::path& session) {
  constexpr double kTolerance = 0.002;  // m
  TempDir dir("recon-imu-tum");
  const std::string name = session.filename().string();
  std::map<std::string, double> ate;
  const std::vector<std::pair<std::string, std::vector<std::string>>> modes = {
      {"2d", {"registration.mode=2d", "registration.fusion=none"}},
      {"3d", {"registration.mode=3d", "registration.fusion=none"}},
      {"combined", {"registration.mode=combined", "registration.fusion=none"}},
      {"vote", {"registration.mode=combined", "registration.fusion=vote"}}};
  for (const auto& [mode, sets] : modes) {
    const nlohmann::json run = RunMode(session, dir.path(), mode, sets, "optimisation");
    ASSERT_TRUE(run.contains("metrics") && run["metrics"]["ate_m"]["rmse"].is_number()) << name << " " << mode;
    ate[mode] = run["metrics"]["ate_m"]["rmse"].get<double>();
    ::testing::Test::RecordProperty(name + "_ate_" + mode, std::to_string(ate[mode]));
  }
  const double best_single = std::min(ate["2d"], ate["3d"]);
  const double best_fused = std::min(ate["combined"], ate["vote"]);
  std::printf("%s ATE (optimised): 2d %.4f m, 3d %.4f m, fused: combined %.4f m, 2d/3d vote %.4f m\n", name.c_str(),
              ate["2d"], ate["3d"], ate["combined"], ate["vote"]);
  EXPECT_LE(best_fused, best_single + kTolerance) << name;
}

}  // namespace recon::test
