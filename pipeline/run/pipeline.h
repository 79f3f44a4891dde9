// The orchestrator: the stages in data-flow order, one line each.
#pragma once

#include <nlohmann/json.hpp>

#include <filesystem>
#include <set>
#include <string>
#include <vector>

#include "pipeline/core/log.h"
#include "pipeline/run/pipeline_config.h"

namespace recon {

// What `recon run` was asked to do.
struct RunRequest {
  std::filesystem::path session;              // session folder
  std::filesystem::path work_dir = "recon_work";  // holds cache/ and runs/
  std::string name;                           // run name; default: the session folder's name
  std::string until;                          // last stage to run; empty = all
  std::set<std::string> force;                // stages to recompute although cached ("all" = every stage)
};

// The stage names, in data-flow order.
const std::vector<std::string>& StageNames();

// For each stage, the config sections whose options are part of its cache keys.
nlohmann::json StageSections();

struct RunResult {
  std::filesystem::path run_dir;  // runs/<name>
  nlohmann::json manifest;        // what run.json holds
};

// Runs the pipeline and writes runs/<name>/run.json and the outputs. When a stage fails it writes
// runs/<name>/run.failed.json (status "failed" and the error) instead, leaving the last successful
// run's files untouched, and rethrows the error. Throws UsageError for unknown stage names in until/force.
RunResult RunPipeline(const RunRequest& request, const PipelineConfig& config, const ConfigLoader& loader,
                      Logger* log);

}  // namespace recon
