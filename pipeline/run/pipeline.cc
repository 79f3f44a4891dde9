#include "pipeline/run/pipeline.h"

#include <fmt/format.h>

#include <chrono>
#include <ctime>

#include "pipeline/cache/cache.h"
#include "pipeline/core/error.h"
#include "pipeline/core/fs.h"
#include "pipeline/core/version.h"
#include "pipeline/stage/context.h"
#include "pipeline/run/run_folder.h"
#include "pipeline/run/run_manifest.h"
#include "pipeline/run/stage_table.h"
#include "pipeline/core/trajectory_io.h"
#include "pipeline/eval/edge_metrics.h"

#include <map>

namespace recon {
namespace {

std::string NowIso8601() {
  const std::time_t now = std::time(nullptr);
  char buf[32];
  std::strftime(buf, sizeof(buf), "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&now));
  return buf;
}

void CheckStageName(const std::vector<std::string>& names, const std::string& name, const char* flag) {
  for (const std::string& s : names)
    if (s == name) return;
  std::string list;
  for (const std::string& s : names) list += (list.empty() ? "" : ", ") + s;
  throw UsageError(fmt::format("{} {}: unknown stage (stages: {})", flag, name, list));
}

// An earlier trajectory's accuracy, to compare with the final one: the odometry (run.json
// "metrics_odometry", odometry.txt) and, when bundle adjustment ran, the pose graph's alone
// ("metrics_pose_graph").
void EvaluateEarlier(const SessionInfo& session, const std::vector<StampedPose>& trajectory, const PipelineConfig& cfg,
                     const char* key, const char* file, nlohmann::json* m) {
  if (!cfg.run.evaluate || session.groundtruth_file.empty()) return;
  if (trajectory.empty()) return;  // nothing placed (a session not localised): its own summary says why
  const std::vector<StampedPose>& gt = session.groundtruth;
  try {
    nlohmann::json j = MetricsToJson(EvaluateTrajectory(gt, trajectory, cfg.eval));
    if (file != nullptr) j["trajectory"] = file;
    (*m)[key] = j;
  } catch (const InputError&) {
  }
}

// Relative-pose accuracy of the registered pairs, for the selected estimate and, where the edge
// carries them, its 2d, 3d and imu sub-estimates and the vote's result: within 5 cm and 3 degrees, and the RMSE.
nlohmann::json EvaluatePairs(const std::vector<StampedPose>& gt, const std::vector<Edge>& edges, const EvalOptions& o) {
  std::map<std::string, std::vector<RelativePose>> by;
  const auto add = [&](const char* name, const Edge& e, bool ok, const Eigen::Isometry3d& T) {
    by[name].push_back({e.t_i, e.t_j, ok, ok ? T : Eigen::Isometry3d::Identity()});
  };
  for (const Edge& e : edges) {
    by["selected"].push_back({e.t_i, e.t_j, e.ok, e.T_i_j});
    if (e.estimate_2d) add("2d", e, e.estimate_2d->ok, e.estimate_2d->T_i_j);
    if (e.estimate_3d) add("3d", e, e.estimate_3d->ok, e.estimate_3d->T_i_j);
    if (e.imu) add("imu", e, e.imu->ok, e.imu->T_i_j);
    if (e.vote) add("vote", e, e.vote->ok, e.vote->T_i_j);
  }
  nlohmann::json out = {{"tolerance_m", o.pair_tolerance_m}, {"tolerance_deg", o.pair_tolerance_deg}};
  for (const auto& [name, list] : by)
    out[name] = RelativePoseStatsToJson(EvaluateRelativePoses(gt, list, o.pair_tolerance_m, o.pair_tolerance_deg, 0.05));
  return out;
}

// Evaluates the trajectory against the session's ground truth (when it has one): eval.json and
// run.json "metrics". Too few associated poses is a warning, not a failure.
void Evaluate(const SessionInfo& session, const std::vector<StampedPose>& trajectory, const std::vector<Edge>& edges,
              const std::vector<double>& keyframe_times, const PipelineConfig& cfg, Logger* log,
              const std::filesystem::path& run_dir, nlohmann::json* m) {
  if (!cfg.run.evaluate || session.groundtruth_file.empty()) return;
  if (trajectory.empty()) return;  // nothing placed (a session not localised): its own summary says why
  const std::vector<StampedPose>& gt = session.groundtruth;
  try {
    const TrajectoryMetrics metrics = EvaluateTrajectory(gt, trajectory, cfg.eval);
    nlohmann::json j = MetricsToJson(metrics, /*per_pose=*/true);
    j["pairs"] = EvaluatePairs(gt, edges, cfg.eval);
    // Steps into keyframes against the others (a trajectory anchored to its keyframes must not jump there).
    if (!keyframe_times.empty())
      j["rpe_one_frame"] = StepErrorSplitToJson(OneFrameErrorSplit(gt, trajectory, keyframe_times, 0.05, cfg.eval.max_dt));
    j["trajectory"] = "trajectory.txt";
    WriteFileAtomic(run_dir / "eval.json", j.dump(1) + "\n");
    (*m)["outputs"]["eval"] = "eval.json";
    j.erase("ate_per_pose");
    (*m)["metrics"] = j;
    log->Info("trajectory vs ground truth: ATE RMSE {:.4f} m over {} poses{}", metrics.ate_m.rmse, metrics.associated,
              metrics.rpe_trans_m ? fmt::format(", RPE {:.4f} m / {:.3f} deg per {:g} s", metrics.rpe_trans_m->rmse,
                                                metrics.rpe_rot_deg->rmse, metrics.rpe_delta_s)
                                  : "");
  } catch (const InputError& e) {
    log->Warn("not evaluated against {}: {}", session.groundtruth_file, e.what());
  }
}

// The stages a shard may run: those before the first one that needs pairs of frames or the whole
// session (decode, depth_filter, features, features_3d), and for --pairs that first one (registration).
struct ShardPlan {
  std::optional<FrameRange> decode_range;
  std::optional<FrameRange> pairs;
  std::string until;
  std::string name_suffix;
  nlohmann::json manifest;
};

std::string StageList(const StageTable& stages, size_t end) {
  std::string list;
  for (size_t i = 0; i < end && i < stages.size(); ++i) list += (list.empty() ? "" : ", ") + stages[i].decl.name;
  return list;
}

FrameRange CheckRange(const FrameRange& r, size_t frames, const char* flag) {
  if (r.first >= r.end)
    throw UsageError(fmt::format("{} {}:{}: the range is empty (A:B means frames A to B-1)", flag, r.first, r.end));
  if (r.first >= frames)
    throw UsageError(
        fmt::format("{} {}:{}: the session has {} frames (0 to {})", flag, r.first, r.end, frames, frames - 1));
  return {r.first, std::min(r.end, frames)};
}

std::optional<ShardPlan> PlanShard(const RunRequest& req, const StageTable& stages, const SessionInfo& session,
                                   const PipelineConfig& cfg) {
  const size_t frames = session.frames.size();
  if (!req.frames && !req.pairs) return std::nullopt;
  if (req.frames && req.pairs)
    throw UsageError("--frames and --pairs cannot be combined (--pairs runs the per-frame stages on the frames its "
                     "pairs need)");
  size_t per_frame_end = stages.size();  // the first stage with pairs or the session as items
  for (size_t i = 0; i < stages.size(); ++i)
    if (stages[i].decl.granularity == Granularity::kPair || stages[i].decl.granularity == Granularity::kSession) {
      per_frame_end = i;
      break;
    }
  size_t until = stages.size();
  for (size_t i = 0; i < stages.size(); ++i)
    if (stages[i].decl.name == req.until) until = i;
  ShardPlan p;
  p.until = req.until;
  if (req.frames) {
    if (per_frame_end == 0) throw UsageError("--frames: this pipeline has no per-frame stage");
    if (req.until.empty()) {  // all the per-frame stages
      until = per_frame_end - 1;
      p.until = stages[until].decl.name;
    }
    if (until >= per_frame_end)
      throw UsageError(fmt::format("--frames runs per-frame stages only: --until must be one of {} (the stages after "
                                   "them need the whole session)",
                                   StageList(stages, per_frame_end)));
    p.decode_range = CheckRange(*req.frames, frames, "--frames");
    p.name_suffix = fmt::format(".frames-{}-{}", p.decode_range->first, p.decode_range->end);
    p.manifest = {{"frames", {p.decode_range->first, p.decode_range->end}}};
  } else {
    if (per_frame_end >= stages.size() || stages[per_frame_end].decl.granularity != Granularity::kPair)
      throw UsageError("--pairs: this pipeline has no stage of frame pairs");
    const std::string& pair_stage = stages[per_frame_end].decl.name;
    if (!req.until.empty() && until != per_frame_end)
      throw UsageError(fmt::format("--pairs runs up to {} (--until {} or no --until)", pair_stage, pair_stage));
    p.until = pair_stage;
    // Checked before any work (RunPairs checks it again).
    if (const auto why = RegistrationStage::WhyNotPairwise(cfg.registration, session)) throw UsageError("--pairs: " + *why);
    p.pairs = CheckRange(*req.pairs, frames, "--pairs");
    // A pair reaches back to its earlier frame, a second neighbour two frames.
    p.decode_range = FrameRange{p.pairs->first >= 2 ? p.pairs->first - 2 : 0, p.pairs->end};
    p.name_suffix = fmt::format(".pairs-{}-{}", p.pairs->first, p.pairs->end);
    p.manifest = {{"pairs", {p.pairs->first, p.pairs->end}}};
  }
  return p;
}

}  // namespace

RunResult RunPipeline(const RunRequest& req, const PipelineConfig& cfg, const ConfigLoader& loader, Logger* log) {
  return RunPipeline(req, cfg, loader, log, DefaultStages());
}

RunResult RunPipeline(const RunRequest& req, const PipelineConfig& cfg, const ConfigLoader& loader, Logger* log,
                      const StageTable& table) {
  const auto start = std::chrono::steady_clock::now();
  // The session is read first: a missing folder is a bad-input error before anything is created.
  StageResults results;
  results.session = ReadSession(req.session, cfg.decode);
  const SessionInfo& session = results.session;
  // A monocular session runs the monocular table in place of the default one.
  const StageTable& stages = session.mono && &table == &DefaultStages() ? MonoStages() : table;
  const std::vector<std::string> names = StageNamesOf(stages);
  if (!req.until.empty()) CheckStageName(names, req.until, "--until");
  for (const std::string& f : req.force)
    if (f != "all") CheckStageName(names, f, "--force");
  const std::optional<ShardPlan> shard = PlanShard(req, stages, session, cfg);
  const std::string until = shard ? shard->until : req.until;
  const std::string name = !req.name.empty() ? req.name : session.name + (shard ? shard->name_suffix : "");
  CheckRunName(name);

  Cache cache(req.work_dir / "cache", log);
  if (const int swept = cache.SweepStaleTemporaries())
    log->Info("removed {} unfinished cache entr{} left by interrupted runs", swept, swept == 1 ? "y" : "ies");
  RunContext ctx(&cache, log, cfg.run.threads, req.force);
  // The session's depth noise model, for every stage that weighs or thresholds by depth noise.
  PipelineConfig stage_cfg = cfg;
  const DepthNoise noise = SessionDepthNoise(session, cfg.decode);
  stage_cfg.icp.depth_noise = stage_cfg.ransac.depth_noise = stage_cfg.ba.depth_noise = noise;
  stage_cfg.registration.mode = RegistrationStage::ResolvedMode(cfg.registration, session);
  // A monocular trajectory is up to scale: it is evaluated after a Sim(3) alignment.
  PipelineConfig eval_cfg = cfg;
  if (session.mono) {
    eval_cfg.eval.sim3 = true;
    log->Info("monocular session: no depth; the trajectory is up to scale and evaluated after a Sim(3) alignment");
  }
  if (cfg.registration.mode == "auto" && session.stereo)
    log->Info("stereo session: registration.mode auto is 2d (feature-based; ICP on matched depth is biased)");
  // Everything is written into a staging folder, published as runs/NAME only when the run succeeds.
  RunFolder folder(req.work_dir / "runs", name);
  const std::filesystem::path& out = folder.staging();
  RunResult result;
  result.run_dir = folder.final_dir();
  nlohmann::json& m = result.manifest;
  m = {{"recon_version", kReconVersion}, {"run", name}, {"started", NowIso8601()}, {"status", "running"},
       {"threads", ctx.threads()}, {"until", until}, {"config", loader.ToJson()},
       {"work_dir", std::filesystem::absolute(req.work_dir).lexically_normal().string()},
       {"stage_sections", StageSectionsOf(stages)}};
  log->Info("session {} ({} format, {} frames; intrinsics from {})", session.dir.string(), session.format,
            session.frames.size(), session.intrinsics_source);
  if (shard) {
    m["shard"] = shard->manifest;
    if (shard->pairs)
      log->Info("shard: pairs ending in frames {} to {}, up to {}", shard->pairs->first, shard->pairs->end - 1, until);
    else
      log->Info("shard: frames {} to {}, up to {}", shard->decode_range->first, shard->decode_range->end - 1, until);
  }

  // A failed run becomes runs/NAME.failed (run.failed.json and what it produced); runs/NAME, the last
  // complete run, is not touched.
  auto finish = [&](const std::string& status) {
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    m["status"] = status;
    m["seconds"] = seconds;
    m["damaged_entries"] = cache.damaged_count();
    m["stages"] = nlohmann::json::array();
    const std::vector<StageStats> stats = ctx.AllStats();
    for (const StageStats& s : stats) m["stages"].push_back(StageStatsToJson(s));
    if (status == "ok") {
      WriteFileAtomic(out / "timings.json", FrameTimingsToJson(ctx.FrameSeconds(), session.frames.size()).dump() + "\n");
      m["outputs"]["timings"] = "timings.json";
      WriteFileAtomic(out / "config.yaml", loader.EmitYaml());
      WriteRunManifest(out, m);
      folder.Publish();
    } else {
      WriteFailedRunManifest(out, m);
      folder.PublishFailure();
    }
    return FormatStageTable(stats, seconds);
  };
  auto finish_ok = [&]() {
    const std::string summary_table = finish("ok");
    log->Info("stage summary:\n{}", summary_table);
    log->Info("outputs in {}", result.run_dir.string());
    return result;
  };
  // The stages in flow order up to --until; the trajectory is evaluated once it is final (after the
  // last trajectory stage that runs).
  size_t last = stages.size() - 1;
  for (size_t i = 0; i < stages.size(); ++i)
    if (stages[i].decl.name == until) last = i;
  size_t evaluate_after = stages.size();  // (a shard has no trajectory)
  for (size_t i = 0; i <= last && !shard; ++i)
    if (stages[i].trajectory) evaluate_after = i;
  // The stage under way, for the failure record.
  std::string stage = stages.front().decl.name;
  auto fail = [&](const std::string& message, int exit_code) {
    m["error"] = {{"message", message}, {"exit_code", exit_code}, {"stage", stage}};
    try {
      finish("failed");
      log->Info("the failed attempt's record and outputs are in {}", FailedRunDir(result.run_dir).string());
    } catch (const Error& e) {
      log->Warn("could not keep the failed attempt's record: {}", e.what());
    }
  };

  try {
    StageStep step{ctx, stage_cfg, results, out, m, shard ? shard->decode_range : std::nullopt,
                   shard ? shard->pairs : std::nullopt};
    for (size_t i = 0; i <= last; ++i) {
      stage = stages[i].decl.name;
      stages[i].run(step);
      if (i != evaluate_after) continue;
      if (results.optimisation)
        EvaluateEarlier(session, results.registration->trajectory, cfg, "metrics_odometry", "odometry.txt", &m);
      if (results.ba && results.ba->summary.value("ran", false))
        EvaluateEarlier(session, results.optimisation->trajectory, cfg, "metrics_pose_graph", nullptr, &m);
      std::vector<double> keyframe_times;
      if (results.optimisation)
        for (const PoseGraphNode& n : results.optimisation->graph.nodes) keyframe_times.push_back(n.t);
      if (results.mono)
        for (size_t f : results.mono->keyframes) keyframe_times.push_back(session.frames[f].t);
      static const std::vector<Edge> kNoEdges;
      Evaluate(session, *results.Trajectory(), results.registration ? results.registration->edges : kNoEdges,
               keyframe_times, eval_cfg, log, out, &m);
    }
    return finish_ok();
  } catch (const Error& e) {
    fail(e.what(), static_cast<int>(e.code()));
    throw;
  } catch (const std::exception& e) {
    fail(std::string("internal error: ") + e.what(), static_cast<int>(ExitCode::kInternal));
    throw;
  }
}

}  // namespace recon
