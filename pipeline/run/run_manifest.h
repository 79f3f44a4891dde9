// The run manifest runs/<name>/run.json: effective config, per-stage keys, hits and misses,
// timings, outputs and metrics.
#pragma once

#include <nlohmann/json.hpp>

#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "pipeline/core/log.h"
#include "pipeline/run/context.h"

namespace recon {

nlohmann::json StageStatsToJson(const StageStats& stats);

// The end-of-run table: items, hits, computed, damaged, failed and time per stage.
std::string FormatStageTable(const std::vector<StageStats>& stats, double total_seconds);

// runs/<name>/timings.json: per stage and in total, the milliseconds of compute spent on each frame's
// share of the work in this run (0 where the stage found the frame's results in the cache). Items run
// in parallel, so these are thread times: on 2 busy threads their sum is about twice the wall time.
// Session-wide work (vocabulary, optimisation, meshing, file encoding) is not per frame and not here.
nlohmann::json FrameTimingsToJson(const std::map<std::string, std::vector<double>>& seconds, size_t frames);

// Writes run.json atomically.
void WriteRunManifest(const std::filesystem::path& run_dir, const nlohmann::json& manifest);

// Reads a run.json (for inspect/compare); throws InputError naming the file.
nlohmann::json ReadRunManifest(const std::filesystem::path& run_dir);

}  // namespace recon
