#include "pipeline/run/pipeline.h"

#include <fmt/format.h>

#include <chrono>
#include <ctime>

#include "pipeline/cache/cache.h"
#include "pipeline/core/error.h"
#include "pipeline/core/fs.h"
#include "pipeline/core/version.h"
#include "pipeline/run/context.h"
#include "pipeline/run/run_folder.h"
#include "pipeline/run/run_manifest.h"
#include "stages/decode/decode_stage.h"
#include "stages/depth_filter/depth_filter_stage.h"
#include "stages/export/export_stage.h"
#include "stages/features/cloud_stage.h"
#include "stages/features/features_stage.h"
#include "stages/loop_closure/loop_closure_stage.h"
#include "stages/optimisation/optimisation_stage.h"
#include "stages/registration/registration_stage.h"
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

void CheckStageName(const std::string& name, const char* flag) {
  for (const std::string& s : StageNames())
    if (s == name) return;
  std::string list;
  for (const std::string& s : StageNames()) list += (list.empty() ? "" : ", ") + s;
  throw UsageError(fmt::format("{} {}: unknown stage (stages: {})", flag, name, list));
}

nlohmann::json SessionToJson(const SessionInfo& s, const Intrinsics& decoded) {
  const Intrinsics& k = s.intrinsics;
  return {{"path", s.dir.string()},
          {"name", s.name},
          {"format", s.format},
          {"frames", s.frames.size()},
          {"rgb_listed", s.rgb_listed},
          {"depth_listed", s.depth_listed},
          {"intrinsics",
           {{"width", k.width}, {"height", k.height}, {"fx", k.fx}, {"fy", k.fy}, {"cx", k.cx}, {"cy", k.cy},
            {"dist", k.dist}}},
          {"decoded_intrinsics_distortion_free", !decoded.HasDistortion()},
          {"intrinsics_source", s.intrinsics_source},
          {"depth_scale", s.depth_scale},
          {"imu", s.imu_file.empty() ? nlohmann::json(nullptr)
                                     : nlohmann::json{{"file", s.imu_file},
                                                      {"samples", s.imu.size()},
                                                      {"gyro", s.imu_has_gyro}}},
          {"groundtruth", s.groundtruth_file.empty() ? nlohmann::json(nullptr) : nlohmann::json(s.groundtruth_file)}};
}

// trajectory.txt (TUM) and edges.json (every registered pair), written atomically.
void WriteTrajectoryOutputs(const std::filesystem::path& run_dir, const std::vector<StampedPose>& trajectory,
                            const std::vector<Edge>& edges, nlohmann::json* m) {
  CreateDirectories(run_dir);
  // trajectory.txt is the best estimate so far (the optimisation stage overwrites it); odometry.txt
  // stays the odometry chain.
  WriteFileAtomic(run_dir / "trajectory.txt", FormatTumTrajectory(trajectory));
  WriteFileAtomic(run_dir / "odometry.txt", FormatTumTrajectory(trajectory));
  (*m)["outputs"]["odometry"] = "odometry.txt";
  nlohmann::json list = nlohmann::json::array();
  for (const Edge& e : edges) list.push_back(EdgeToJson(e));
  WriteFileAtomic(run_dir / "edges.json", list.dump(1) + "\n");
  (*m)["outputs"]["trajectory"] = "trajectory.txt";
  (*m)["outputs"]["edges"] = "edges.json";
}

// loops.json: the keyframes, every candidate with its verdict, and the accepted loops.
void WriteLoopOutputs(const std::filesystem::path& run_dir, const LoopClosureStage& lc, nlohmann::json* m) {
  nlohmann::json loops = nlohmann::json::array();
  for (const LoopRecord& l : lc.loops()) {
    nlohmann::json j = EdgeToJson(l.edge);
    j["sources"] = l.sources;
    j["bow_score"] = l.bow_score;
    loops.push_back(j);
  }
  const nlohmann::json out = {{"keyframes", lc.keyframes()}, {"loops", loops}, {"candidates", lc.candidates()}};
  WriteFileAtomic(run_dir / "loops.json", out.dump(1) + "\n");
  (*m)["outputs"]["loops"] = "loops.json";
}

// The optimised trajectory (trajectory.txt), and the pose graph as g2o text and JSON.
void WriteGraphOutputs(const std::filesystem::path& run_dir, const OptimisationStage& opt, nlohmann::json* m) {
  WriteFileAtomic(run_dir / "trajectory.txt", FormatTumTrajectory(opt.Trajectory()));
  WriteFileAtomic(run_dir / "pose_graph.g2o", WriteG2o(opt.graph()));
  WriteFileAtomic(run_dir / "pose_graph_initial.g2o", WriteG2o(opt.initial_graph()));
  nlohmann::json j = PoseGraphToJson(opt.graph());
  j["summary"] = opt.summary();
  WriteFileAtomic(run_dir / "pose_graph.json", j.dump(1) + "\n");
  (*m)["outputs"]["pose_graph_g2o"] = "pose_graph.g2o";
  (*m)["outputs"]["pose_graph_initial_g2o"] = "pose_graph_initial.g2o";
  (*m)["outputs"]["pose_graph"] = "pose_graph.json";
}

// The odometry-only trajectory's ATE (run.json "metrics_odometry"), to compare with the optimised one.
void EvaluateOdometry(const SessionInfo& session, const std::vector<StampedPose>& odometry, const PipelineConfig& cfg,
                      nlohmann::json* m) {
  if (!cfg.run.evaluate || session.groundtruth_file.empty()) return;
  const std::vector<StampedPose>& gt = session.groundtruth;
  try {
    nlohmann::json j = MetricsToJson(EvaluateTrajectory(gt, odometry, cfg.eval));
    j["trajectory"] = "odometry.txt";
    (*m)["metrics_odometry"] = j;
  } catch (const InputError&) {
  }
}

// Relative-pose accuracy of the registered pairs, for the selected estimate and, where the edge
// carries them, its 2d, 3d and imu sub-estimates and the vote's result: within 5 cm and 3 degrees, and the RMSE.
nlohmann::json EvaluatePairs(const std::vector<StampedPose>& gt, const std::vector<Edge>& edges, const EvalOptions& o) {
  std::map<std::string, std::vector<RelativePose>> by;
  for (const Edge& e : edges) {
    by["selected"].push_back({e.t_i, e.t_j, e.ok, e.T_i_j});
    for (const char* sub : {"2d", "3d", "imu", "vote"})
      if (e.diagnostics.contains(sub) && e.diagnostics[sub].is_object()) {
        const auto& d = e.diagnostics[sub];
        const bool ok = d.value("ok", false) && d.contains("T_i_j");
        by[sub].push_back({e.t_i, e.t_j, ok, ok ? IsometryFromJson(d.at("T_i_j")) : Eigen::Isometry3d::Identity()});
      }
  }
  nlohmann::json out = {{"tolerance_m", o.pair_tolerance_m}, {"tolerance_deg", o.pair_tolerance_deg}};
  for (const auto& [name, list] : by)
    out[name] = RelativePoseStatsToJson(EvaluateRelativePoses(gt, list, o.pair_tolerance_m, o.pair_tolerance_deg, 0.05));
  return out;
}

// Evaluates the trajectory against the session's ground truth (when it has one): eval.json and
// run.json "metrics". Too few associated poses is a warning, not a failure.
void Evaluate(const SessionInfo& session, const std::vector<StampedPose>& trajectory, const std::vector<Edge>& edges,
              const PipelineConfig& cfg, Logger* log, const std::filesystem::path& run_dir, nlohmann::json* m) {
  if (!cfg.run.evaluate || session.groundtruth_file.empty()) return;
  const std::vector<StampedPose>& gt = session.groundtruth;
  try {
    const TrajectoryMetrics metrics = EvaluateTrajectory(gt, trajectory, cfg.eval);
    nlohmann::json j = MetricsToJson(metrics, /*per_pose=*/true);
    j["pairs"] = EvaluatePairs(gt, edges, cfg.eval);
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

}  // namespace

nlohmann::json StageSections() {
  // The config sections whose options enter each stage's cache keys (run.json "stage_sections").
  return {{"decode", {"decode"}},
          {"depth_filter", {"depth_filter"}},
          {"features", {"features"}},
          {"features_3d", {"cloud"}},
          {"registration", {"registration", "matching", "ransac", "global", "icp", "imu", "imu_calibration", "vote"}},
          {"vocabulary", {"vocabulary"}},
          {"loop_closure", {"loop_closure", "registration", "matching", "ransac", "global", "icp"}},
          {"optimisation", {"optimisation"}},
          {"export", {"export", "tsdf", "mesh", "gltf", "octomap", "occupancy"}}};
}

const std::vector<std::string>& StageNames() {
  static const std::vector<std::string> names = {"decode",       "depth_filter", "features",     "features_3d",
                                                 "registration", "vocabulary",   "loop_closure", "optimisation",
                                                 "export"};
  return names;
}

RunResult RunPipeline(const RunRequest& req, const PipelineConfig& cfg, const ConfigLoader& loader, Logger* log) {
  if (!req.until.empty()) CheckStageName(req.until, "--until");
  for (const std::string& f : req.force)
    if (f != "all") CheckStageName(f, "--force");
  const auto start = std::chrono::steady_clock::now();

  // The session is read first: a missing folder is a bad-input error before anything is created.
  SessionInfo session = ReadSession(req.session, cfg.decode);
  const std::string name = req.name.empty() ? session.name : req.name;
  CheckRunName(name);

  Cache cache(req.work_dir / "cache", log);
  if (const int swept = cache.SweepStaleTemporaries())
    log->Info("removed {} unfinished cache entr{} left by interrupted runs", swept, swept == 1 ? "y" : "ies");
  RunContext ctx(&cache, log, cfg.run.threads, req.force);
  // Everything is written into a staging folder, published as runs/NAME only when the run succeeds.
  RunFolder folder(req.work_dir / "runs", name);
  const std::filesystem::path& out = folder.staging();
  RunResult result;
  result.run_dir = folder.final_dir();
  nlohmann::json& m = result.manifest;
  m = {{"recon_version", kReconVersion}, {"run", name}, {"started", NowIso8601()}, {"status", "running"},
       {"threads", ctx.threads()}, {"until", req.until}, {"config", loader.ToJson()},
       {"work_dir", std::filesystem::absolute(req.work_dir).lexically_normal().string()},
       {"stage_sections", StageSections()}};
  log->Info("session {} ({} format, {} frames; intrinsics from {})", session.dir.string(), session.format,
            session.frames.size(), session.intrinsics_source);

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
      WriteFileAtomic(out / kFailedManifestName, m.dump(1) + "\n");
      folder.PublishFailure();
    }
    return FormatStageTable(stats, seconds);
  };
  auto stop_after = [&](const char* stage) { return req.until == stage; };
  auto finish_ok = [&]() {
    const std::string table = finish("ok");
    log->Info("stage summary:\n{}", table);
    log->Info("outputs in {}", result.run_dir.string());
    return result;
  };
  // The stage under way, for the failure record.
  std::string stage = "decode";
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
    DecodeStage decode(&ctx, session, cfg.decode);
    decode.Run();
    m["session"] = SessionToJson(session, decode.intrinsics());
    m["frames_used"] = decode.good_frames().size();
    m["skipped_frames"] = nlohmann::json::array();
    for (const auto& f : decode.skipped()) m["skipped_frames"].push_back({{"frame", f.label}, {"reason", f.reason}});
    if (stop_after("decode")) return finish_ok();
    stage = "depth_filter";
    DepthFilterStage depth_filter(&ctx, decode, cfg.depth_filter);
    depth_filter.Run();
    if (stop_after("depth_filter")) return finish_ok();
    stage = "features";
    FeaturesStage features(&ctx, decode, depth_filter, cfg.features);
    features.Run();
    if (stop_after("features")) return finish_ok();
    stage = "features_3d";
    CloudStage clouds(&ctx, decode, depth_filter, cfg.cloud, RegistrationStage::Uses3d(cfg.registration));
    clouds.Run();
    if (stop_after("features_3d")) return finish_ok();
    stage = "registration";
    RegistrationStage registration(&ctx, session, features, clouds, cfg.registration, cfg.matching, cfg.ransac,
                                   cfg.global, cfg.icp, cfg.fusion);
    registration.Run();
    WriteTrajectoryOutputs(out, registration.Trajectory(), registration.edges(), &m);
    if (stop_after("registration")) {
      Evaluate(session, registration.Trajectory(), registration.edges(), cfg, log, out, &m);
      return finish_ok();
    }
    stage = "loop_closure";
    LoopClosureStage loop_closure(&ctx, session, features, clouds, registration, cfg.loop_closure, cfg.vocabulary,
                                  cfg.registration, cfg.matching, cfg.ransac, cfg.global, cfg.icp);
    loop_closure.Run();
    WriteLoopOutputs(out, loop_closure, &m);
    if (stop_after("vocabulary") || stop_after("loop_closure")) {
      Evaluate(session, registration.Trajectory(), registration.edges(), cfg, log, out, &m);
      return finish_ok();
    }
    stage = "optimisation";
    OptimisationStage optimisation(&ctx, registration, loop_closure, cfg.optimisation);
    optimisation.Run();
    WriteGraphOutputs(out, optimisation, &m);
    EvaluateOdometry(session, registration.Trajectory(), cfg, &m);
    Evaluate(session, optimisation.Trajectory(), registration.edges(), cfg, log, out, &m);
    if (stop_after("optimisation")) return finish_ok();
    stage = "export";
    std::map<size_t, StampedPose> poses;
    const std::vector<StampedPose> final_trajectory = optimisation.Trajectory();
    for (size_t k = 0; k < final_trajectory.size(); ++k) poses[registration.frames()[k]] = final_trajectory[k];
    ExportStage exporter(&ctx, decode, depth_filter, poses, cfg.exporting);
    exporter.Run(out);
    for (const auto& item : exporter.outputs().items()) m["outputs"][item.key()] = item.value();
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
