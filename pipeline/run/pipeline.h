// The orchestrator: the stages in data-flow order, one line each.
#pragma once

#include <nlohmann/json.hpp>

#include <filesystem>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "pipeline/core/log.h"
#include "pipeline/run/pipeline_config.h"
#include "pipeline/stage/context.h"

namespace recon {

// What `recon run` was asked to do.
struct RunRequest {
  std::filesystem::path session;              // session folder
  std::filesystem::path work_dir = "recon_work";  // holds cache/ and runs/
  std::string name;                           // run name; default: the session folder's name
  std::string until;                          // last stage to run; empty = all
  std::set<std::string> force;                // stages to recompute although cached ("all" = every stage)
  // One shard of a session's work, to fill a shared cache from several processes or machines; a full
  // run of the session then finds those entries. `frames`: the per-frame stages (up to `until`, which
  // must be one of them; all of them when `until` is empty) on those session frames. `pairs`: registration of the pairs whose later
  // frame is in the range (and the per-frame stages on the frames they need), `until` registration.
  // An end past the session's last frame means "to the end". The run is named <session>.frames-A-B
  // (or .pairs-A-B) unless `name` is given.
  std::optional<FrameRange> frames;
  std::optional<FrameRange> pairs;
};

struct PipelineStage;  // pipeline/run/stage_table.h
using StageTable = std::vector<PipelineStage>;

struct RunResult {
  std::filesystem::path run_dir;  // runs/<name>
  nlohmann::json manifest;        // what run.json holds
};

// Runs the pipeline, writing run.json and the outputs into a staging folder that is published as
// runs/<name> only when the run succeeds (pipeline/run/run_folder.h). When a stage fails, the staging
// folder becomes runs/<name>.failed (run.failed.json: status "failed", the error and the stage, beside
// what was produced), the last complete run's folder is left untouched, and the error is rethrown.
// Throws UsageError for unknown stage names in until/force and for a bad run name.
RunResult RunPipeline(const RunRequest& request, const PipelineConfig& config, const ConfigLoader& loader,
                      Logger* log);

// The same with another stage table (DefaultStages() extended, as docs/architecture.md shows).
RunResult RunPipeline(const RunRequest& request, const PipelineConfig& config, const ConfigLoader& loader,
                      Logger* log, const StageTable& stages);

}  // namespace recon
