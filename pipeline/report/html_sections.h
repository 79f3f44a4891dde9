// The sections of the report page, each an HTML fragment drawn from a RunData.
#pragma once

#include <filesystem>
#include <map>
#include <string>
#include <utility>

#include "pipeline/report/run_data.h"

namespace recon::report {

// Title, session facts, status, timing and the ATE / RPE table (odometry and optimised).
std::string SummarySection(const RunData& d);

// Per-stage table (items, cache hits, computed, failures, time, summary) and a time bar chart.
std::string StagesSection(const RunData& d);

// Two projections of the trajectories (ground truth, odometry, optimised coloured by ATE, loops).
std::string TrajectorySection(const RunData& d);

// ATE and RPE over time, optimised against odometry.
std::string ErrorsSection(const RunData& d);

// Registration edges: counts, matches and inliers over time, failed and broken edges.
std::string RegistrationSection(const RunData& d);

// Loop closures: verified loops (with their weight in the optimised graph) and candidates.
std::string LoopsSection(const RunData& d);

// The 3D view of the mesh (three.js inlined from `assets_dir`), or a note when there is none.
std::string MeshSection(const RunData& d, const std::filesystem::path& assets_dir);

// The weight of each loop edge (i, j) in the optimised pose graph (pose_graph.json: edge_weights,
// pruned_edges) and whether the optimiser pruned it.
struct LoopWeight {
  double weight = 1.0;
  bool pruned = false;
  bool Rejected() const { return pruned || weight < 0.5; }
};
std::map<std::pair<int, int>, LoopWeight> LoopWeights(const nlohmann::json& pose_graph);

}  // namespace recon::report
