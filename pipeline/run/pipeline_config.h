// The whole configuration of a run: one section per stage plus "run" and "eval".
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "pipeline/config/config.h"
#include "pipeline/eval/trajectory_metrics.h"
#include "stages/decode/session.h"
#include "stages/depth_filter/depth_filter.h"
#include "stages/features/cloud_features.h"
#include "stages/features/orb_features.h"
#include "stages/export/export_stage.h"
#include "stages/loop_closure/loop_closure_stage.h"
#include "stages/loop_closure/vocabulary.h"
#include "stages/ba/ba_stage.h"
#include "stages/mono/mono_tracker.h"
#include "stages/localize/localize.h"
#include "stages/optimisation/optimiser.h"
#include "stages/registration/global_registration.h"
#include "stages/registration/icp.h"
#include "stages/registration/matching.h"
#include "stages/registration/registration_stage.h"
#include "stages/registration/rigid_ransac.h"

namespace recon {

// Options of the run itself; none of them changes a result, so none is part of any cache key.
struct RunOptions {
  int threads = 0;                 // worker threads; 0 = one per core
  std::string log_level = "info";  // debug | info | warning | error
  bool evaluate = true;            // evaluate against groundtruth.txt when the session has one

  void Describe(OptionVisitor& v);
  void Check() const;
};

struct PipelineConfig {
  RunOptions run;
  DecodeOptions decode;
  DepthFilterOptions depth_filter;
  OrbOptions features;
  CloudOptions cloud;
  RegistrationOptions registration;
  FusionConfig fusion;  // sections imu, imu_calibration, vote
  MatchOptions matching;
  RansacOptions ransac;
  GlobalOptions global;
  IcpOptions icp;
  LoopClosureOptions loop_closure;
  VocabularyOptions vocabulary;
  LoopAcceptanceOptions loop_acceptance;
  OptimiserOptions optimisation;
  BaOptions ba;
  MonoOptions mono;  // monocular sessions only
  LocalizeOptions localize;  // recon localize only
  ExportConfig exporting;
  EvalOptions eval;
};

// A loader bound to `config`'s sections, in data-flow order.
ConfigLoader MakeConfigLoader(PipelineConfig* config);

// Defaults, then `config_file` (if not empty), then each "section.key=value" of `sets`, then the
// cross-field checks. Throws ConfigError naming the file/line or --set and the key.
ConfigLoader LoadConfig(PipelineConfig* config, const std::filesystem::path& config_file,
                        const std::vector<std::string>& sets);

}  // namespace recon
