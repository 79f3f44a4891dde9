// The run layer's side of the run manifest (runs/<name>/run.json): the stage records and tables
// made from the run's StageStats, and timings.json. The manifest itself (its fields, reading,
// writing, versions) is pipeline/manifest/run_manifest.h.
#pragma once

#include <nlohmann/json.hpp>

#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "pipeline/core/log.h"
#include "pipeline/manifest/run_manifest.h"
#include "pipeline/stage/context.h"

namespace recon {

// A stage's statistics as run.json writes them (StageStats is the manifest's StageRecord).
nlohmann::json StageStatsToJson(const StageStats& stats);

// The end-of-run table: items, hits, computed, damaged, failed and time per stage.
std::string FormatStageTable(const std::vector<StageStats>& stats, double total_seconds);

// runs/<name>/timings.json: per stage and in total, the milliseconds of compute spent on each frame's
// share of the work in this run (0 where the stage found the frame's results in the cache). Items run
// in parallel, so these are thread times: on 2 busy threads their sum is about twice the wall time.
// Session-wide work (vocabulary, optimisation, meshing, file encoding) is not per frame and not here.
nlohmann::json FrameTimingsToJson(const std::map<std::string, std::vector<double>>& seconds, size_t frames);

// Writes run.json atomically from the manifest as JSON (the pipeline's writer builds it field by
// field). It goes through the typed RunManifest, so the file is ToJson(RunManifestFromJson(m));
// throws std::logic_error naming the key when `manifest` holds something RunManifest does not carry
// (a field added here must be added there), InputError when a field has the wrong type.
void WriteRunManifest(const std::filesystem::path& run_dir, const nlohmann::json& manifest);
// The same for a failed attempt's run.failed.json in `dir`.
void WriteFailedRunManifest(const std::filesystem::path& dir, const nlohmann::json& manifest);

}  // namespace recon
