// The pipeline as one table: every stage's declaration and the step that runs it, in data-flow order.
// The runner (pipeline.cc), --until / --force, run.json "stage_sections" and the docs' stage table all
// come from here; adding a stage is one entry in DefaultStages() plus its folder under stages/
// (docs/architecture.md walks through it).
#pragma once

#include <nlohmann/json.hpp>

#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "pipeline/stage/context.h"
#include "pipeline/run/pipeline_config.h"
#include "pipeline/stage/stage_decl.h"
#include "stages/decode/decode_stage.h"
#include "stages/depth_filter/depth_filter_stage.h"
#include "stages/export/export_stage.h"
#include "stages/features/cloud_stage.h"
#include "stages/features/features_stage.h"
#include "stages/loop_closure/loop_closure_stage.h"
#include "stages/ba/ba_stage.h"
#include "stages/mono/mono_stage.h"
#include "stages/localize/localize.h"
#include "stages/optimisation/optimisation_stage.h"
#include "stages/registration/registration_stage.h"

namespace recon {

// The results of the stages run so far: what later stages read. Frame stages' results are their
// cached items (read back on demand); session stages' results are values.
struct StageResults {
  SessionInfo session;
  std::unique_ptr<DecodeStage> decode;
  std::unique_ptr<DepthFilterStage> depth_filter;
  std::unique_ptr<FeaturesStage> features;
  std::unique_ptr<CloudStage> features_3d;
  std::optional<Odometry> registration;
  std::optional<KeyframeVocabulary> vocabulary;
  // Loop candidates the detector did not propose, verified and judged with the detected ones: set by a
  // stage of an extended table before loop_closure (tests inject wrong loops with real appearance).
  std::vector<ExtraCandidate> extra_loop_candidates;
  std::optional<LoopClosureResult> loop_closure;
  std::optional<OptimisationResult> optimisation;
  std::optional<BaResult> ba;
  std::optional<MonoResult> mono;  // a monocular session (MonoStages())
  std::optional<LocalizeResult> localize;  // recon localize (LocalizeStages())
  // Results of stages that are not in DefaultStages() (a table extended by a test or a tool), by stage name.
  std::map<std::string, std::shared_ptr<void>> extra;

  // The session's best trajectory so far: bundle-adjusted, else optimised, else the odometry; null
  // before registration.
  const std::vector<StampedPose>* Trajectory() const;
};

// What a stage's step works with.
struct StageStep {
  RunContext& ctx;
  const PipelineConfig& config;
  StageResults& results;
  const std::filesystem::path& run_dir;  // the run's (staging) folder, for the stage's output files
  nlohmann::json& manifest;              // run.json being written: "outputs", "session", ...
  std::optional<FrameRange> decode_range;  // a shard: the frames decoded (and so every per-frame stage's)
  std::optional<FrameRange> pairs;         // a shard: registration of these pairs only (RunPairs)
};

struct PipelineStage {
  StageDecl decl;
  // Computes the stage's results into step.results (from the cache where it can) and writes its files
  // into the run folder.
  std::function<void(StageStep&)> run;
  // Its result is the session's trajectory from here on (the run evaluates after the last such stage it runs).
  bool trajectory = false;
};

using StageTable = std::vector<PipelineStage>;

// decode -> depth_filter -> features -> features_3d -> registration -> vocabulary -> loop_closure ->
// optimisation -> ba -> export.
const StageTable& DefaultStages();

// A monocular session's table: decode -> depth_filter -> features -> mono (tracking, mapping, loops,
// bundle adjustment; trajectory.txt up to scale, cloud.ply of the landmarks; no dense maps).
const StageTable& MonoStages();

// recon localize's table: the default one up to ba (the session's own trajectory), then localize
// (the session placed in `map`'s frame: trajectory.txt, localize.json). No maps are exported.
StageTable LocalizeStages(std::shared_ptr<const SavedMap> map);

// The names, in order.
std::vector<std::string> StageNamesOf(const StageTable& table);

// For each stage, the config sections whose options are part of its cache keys (run.json "stage_sections").
nlohmann::json StageSectionsOf(const StageTable& table);

}  // namespace recon
