// Runs of one real TUM session in several registration modes, shared by the default e2e suite
// (fr3/cabinet from sample_data) and the tests on ../shared (fr3/teddy).
#pragma once

#include <nlohmann/json.hpp>

#include <filesystem>
#include <string>
#include <vector>

namespace recon::test {

// `recon run SESSION --work WORK --name NAME -q [--until UNTIL] --set S...`: its run.json (the test
// fails when the run does).
nlohmann::json RunMode(const std::filesystem::path& session, const std::filesystem::path& work, const std::string& name,
                       const std::vector<std::string>& sets, const std::string& until = "");

// The odometry's ATE RMSE (before loop closure and optimisation), m.
double OdometryAte(const nlohmann::json& run);

// 2D, 3D and both fused variants (combined, the 2D/3D vote) up to the optimisation: the better fused
// one must be within 2 mm of the best single method. Records and prints the four ATEs.
void ExpectFusedNearTheBestSingleMode(const std::filesystem::path& session);

}  // namespace recon::test
