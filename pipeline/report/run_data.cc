#include "pipeline/report/run_data.h"

#include <fmt/format.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>
#include <system_error>

#include "pipeline/core/error.h"
#include "pipeline/core/fs.h"
#include "pipeline/core/trajectory_io.h"
#include "pipeline/core/association.h"
#include "pipeline/manifest/run_layout.h"

namespace recon::report {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// A side file of the run as JSON; null (with a note when `expected`) when absent or malformed.
nlohmann::json ReadSideJson(const fs::path& path, bool expected, std::vector<std::string>* notes) {
  std::error_code ec;
  if (!fs::exists(path, ec)) {
    if (expected) notes->push_back(path.filename().string() + ": not in this run");
    return nullptr;
  }
  const std::optional<std::string> text = TryReadFile(path);
  if (!text) {
    notes->push_back(path.filename().string() + ": cannot be read");
    return nullptr;
  }
  try {
    return nlohmann::json::parse(*text);
  } catch (const nlohmann::json::exception& e) {
    notes->push_back(fmt::format("{}: not valid JSON ({})", path.filename().string(), e.what()));
    return nullptr;
  }
}

std::vector<StampedPose> ReadPoses(const fs::path& path, std::vector<std::string>* notes) {
  std::error_code ec;
  if (!fs::exists(path, ec)) {
    notes->push_back(path.filename().string() + ": not in this run");
    return {};
  }
  try {
    std::vector<StampedPose> poses = ReadTumTrajectory(path);
    std::sort(poses.begin(), poses.end(), [](const StampedPose& a, const StampedPose& b) { return a.t < b.t; });
    return poses;
  } catch (const Error& e) {
    notes->push_back(e.what());
    return {};
  }
}

// The options an evaluation recorded in its metrics ("max_dt_s", "rpe_delta_s", "sim3").
EvalOptions OptionsOf(const nlohmann::json& metrics) {
  EvalOptions o;
  if (!metrics.is_object()) return o;
  o.max_dt = metrics.value("max_dt_s", o.max_dt);
  o.rpe_delta = metrics.value("rpe_delta_s", o.rpe_delta);
  o.sim3 = metrics.value("sim3", o.sim3);
  return o;
}

// Positions (aligned when `alignment` is given) and per-pose errors matched by timestamp.
PlotTrajectory MakePlot(const std::vector<StampedPose>& poses, const std::optional<Alignment>& alignment,
                        const std::vector<PoseError>& per_pose, bool has_groundtruth) {
  PlotTrajectory p;
  p.aligned = alignment.has_value();
  for (const StampedPose& s : poses) {
    p.t.push_back(s.t);
    p.position.push_back(alignment ? alignment->Apply(s.world_from_cam.translation()) : s.world_from_cam.translation());
  }
  if (!has_groundtruth) return p;
  p.error_m.assign(poses.size(), kNaN);
  for (const PoseError& e : per_pose) {
    const size_t k = p.Nearest(e.t);
    if (k < p.t.size() && std::abs(p.t[k] - e.t) < 1e-6) p.error_m[k] = e.error_m;
  }
  return p;
}

// ate_per_pose of an eval JSON ({"t": [...], "error_m": [...]}).
std::vector<PoseError> PerPoseFromJson(const nlohmann::json& eval) {
  std::vector<PoseError> out;
  if (!eval.is_object() || !eval.contains("ate_per_pose")) return out;
  const nlohmann::json& a = eval["ate_per_pose"];
  if (!a.is_object() || !a.contains("t") || !a.contains("error_m")) return out;
  const auto& t = a["t"];
  const auto& e = a["error_m"];
  for (size_t k = 0; k < t.size() && k < e.size(); ++k)
    if (t[k].is_number() && e[k].is_number()) out.push_back({t[k].get<double>(), e[k].get<double>()});
  return out;
}

Alignment FromMetrics(const TrajectoryMetrics& m) {
  Alignment a;
  a.rotation = m.gt_from_est.linear();
  a.translation = m.gt_from_est.translation();
  a.scale = m.scale;
  return a;
}

void FillSeries(const std::vector<PoseError>& per_pose, const std::vector<RpePair>& rpe, double t0, TimeSeries* ate,
                TimeSeries* trans, TimeSeries* rot) {
  for (const PoseError& e : per_pose) ate->t.push_back(e.t - t0), ate->value.push_back(e.error_m);
  for (const RpePair& r : rpe) {
    trans->t.push_back(r.t - t0), trans->value.push_back(r.trans_m);
    rot->t.push_back(r.t - t0), rot->value.push_back(r.rot_deg);
  }
}

// The run's mesh file name: an output ending in .glb, else mesh.glb.
std::string MeshFileOf(const RunManifest& run) {
  for (const auto& [name, file] : run.outputs)
    if (file.size() > 4 && file.compare(file.size() - 4, 4, ".glb") == 0) return file;
  return "mesh.glb";
}

void LoadMesh(RunData* d, bool embed, size_t max_bytes) {
  const fs::path path = d->run_dir / MeshFileOf(d->manifest);
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) {
    d->mesh_note = "This run has no mesh (" + path.filename().string() +
                   "): the export stage did not run or produced none.";
    return;
  }
  d->mesh_file = path.filename().string();
  const auto size = fs::file_size(path, ec);
  if (!embed) {
    d->mesh_note = d->mesh_file + " is not embedded in this page (--no-mesh).";
  } else if (ec || size > max_bytes) {
    d->mesh_note = fmt::format("{} ({:.1f} MB) is larger than the {:.0f} MB the page embeds.", d->mesh_file,
                               static_cast<double>(size) / 1e6, static_cast<double>(max_bytes) / 1e6);
  } else if (std::optional<std::string> bytes = TryReadFile(path)) {
    d->mesh_glb = std::move(*bytes);
  } else {
    d->mesh_note = d->mesh_file + ": cannot be read.";
  }
}

}  // namespace

size_t PlotTrajectory::Nearest(double time) const {
  if (t.empty()) return 0;
  const size_t k = static_cast<size_t>(std::lower_bound(t.begin(), t.end(), time) - t.begin());
  if (k == t.size()) return k - 1;
  if (k > 0 && time - t[k - 1] < t[k] - time) return k - 1;
  return k;
}

std::optional<Alignment> AlignmentFromJson(const nlohmann::json& eval) {
  if (!eval.is_object() || !eval.contains("gt_from_est")) return std::nullopt;
  const nlohmann::json& g = eval["gt_from_est"];
  Alignment a;
  a.scale = eval.value("scale", 1.0);
  try {
    if (g.is_object() && g.contains("quaternion_xyzw") && g.contains("translation")) {
      const auto& q = g["quaternion_xyzw"];
      const auto& t = g["translation"];
      a.rotation = Eigen::Quaterniond(q.at(3).get<double>(), q.at(0).get<double>(), q.at(1).get<double>(),
                                      q.at(2).get<double>())
                       .normalized()
                       .toRotationMatrix();
      a.translation = {t.at(0).get<double>(), t.at(1).get<double>(), t.at(2).get<double>()};
      return a;
    }
    if (g.is_array() && (g.size() == 16 || g.size() == 4)) {
      for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 4; ++c) {
          const double v = g.size() == 16 ? g.at(4 * r + c).get<double>() : g.at(r).at(c).get<double>();
          if (c < 3) a.rotation(r, c) = v;
          else a.translation[r] = v;
        }
      return a;
    }
  } catch (const nlohmann::json::exception&) {
  }
  return std::nullopt;
}

std::vector<RpePair> RelativePoseErrors(const std::vector<StampedPose>& groundtruth,
                                        const std::vector<StampedPose>& estimate, const EvalOptions& options,
                                        double scale) {
  auto sorted = [](std::vector<StampedPose> p) {
    std::sort(p.begin(), p.end(), [](const StampedPose& a, const StampedPose& b) { return a.t < b.t; });
    return p;
  };
  const std::vector<StampedPose> gt = sorted(groundtruth), est = sorted(estimate);
  std::vector<double> et, gtt;
  for (const StampedPose& p : est) et.push_back(p.t);
  for (const StampedPose& p : gt) gtt.push_back(p.t);
  std::vector<double> times;
  std::vector<Eigen::Isometry3d> e, g;
  for (const auto& [i, j] : AssociateByTime(et, gtt, options.max_dt)) {
    times.push_back(et[i]);
    e.push_back(est[i].world_from_cam);
    g.push_back(gt[j].world_from_cam);
  }
  // The pair rule and E = (Q_i⁻¹ Q_j)⁻¹ (P_i⁻¹ P_j) as in trajectory_metrics.cc's ComputeRpe.
  std::vector<RpePair> out;
  for (size_t i = 0; i < times.size(); ++i) {
    size_t j = static_cast<size_t>(std::lower_bound(times.begin(), times.end(), times[i] + options.rpe_delta) -
                                   times.begin());
    if (j >= times.size()) break;
    if (j > 0 && std::abs(times[j - 1] - times[i] - options.rpe_delta) < std::abs(times[j] - times[i] - options.rpe_delta))
      --j;
    if (j <= i) continue;
    Eigen::Isometry3d de = e[i].inverse() * e[j];
    de.translation() *= scale;
    const Eigen::Isometry3d err = (g[i].inverse() * g[j]).inverse() * de;
    const double c = std::clamp((err.linear().trace() - 1.0) / 2.0, -1.0, 1.0);
    out.push_back({times[i], err.translation().norm(), std::acos(c) * 180.0 / M_PI});
  }
  return out;
}

RunData LoadRunData(const fs::path& run_dir, bool embed_mesh, size_t max_mesh_bytes) {
  RunData d;
  d.run_dir = run_dir;
  const fs::path manifest = run_dir / kRunManifestName;
  std::error_code ec;
  if (!fs::is_regular_file(manifest, ec)) {
    const bool failed = fs::exists(run_dir / kFailedManifestName, ec);
    throw InputError(fmt::format("{}: not found ({}a run folder is WORK/runs/NAME, written by `recon run`)",
                                 manifest.string(), failed ? "the run failed, see run.failed.json; " : ""));
  }
  ManifestFile file;
  try {
    file = ReadManifestFile(manifest);
  } catch (const ManifestSyntaxError& e) {  // worded as the report always has
    if (e.parse_error().empty()) throw InputError(manifest.string() + ": expected a JSON object");
    throw InputError(fmt::format("{}: not valid JSON ({})", manifest.string(), e.parse_error()));
  }
  d.manifest = std::move(file.manifest);
  d.run = std::move(file.json);

  const nlohmann::json& session = d.manifest.session;
  if (session.is_object() && session.contains("groundtruth") && session["groundtruth"].is_string() &&
      session.contains("path") && session["path"].is_string()) {
    d.groundtruth_path = fs::path(session["path"].get<std::string>()) / session["groundtruth"].get<std::string>();
  }
  d.edges = ReadSideJson(run_dir / "edges.json", true, &d.notes);
  d.loops = ReadSideJson(run_dir / "loops.json", true, &d.notes);
  d.pose_graph = ReadSideJson(run_dir / "pose_graph.json", false, &d.notes);
  d.eval = ReadSideJson(run_dir / "eval.json", !d.groundtruth_path.empty(), &d.notes);

  std::vector<StampedPose> gt;
  if (!d.groundtruth_path.empty()) {
    if (fs::is_regular_file(d.groundtruth_path, ec)) {
      try {
        gt = ReadTumTrajectory(d.groundtruth_path);
      } catch (const Error& e) {
        d.notes.push_back(e.what());
      }
    } else {
      d.notes.push_back(d.groundtruth_path.string() + ": ground truth not found (was the session moved?)");
    }
  }
  d.has_groundtruth = !gt.empty();

  const std::vector<StampedPose> est = ReadPoses(run_dir / "trajectory.txt", &d.notes);
  const std::vector<StampedPose> odo = ReadPoses(run_dir / "odometry.txt", &d.notes);
  // Ground truth is plotted over the run's time span only (a dataset's groundtruth.txt often covers a
  // whole recording of which the session is a part), with half a second either side.
  double t_min = std::numeric_limits<double>::infinity(), t_max = -t_min;
  for (const auto* poses : {&est, &odo})
    for (const StampedPose& p : *poses) {
      t_min = std::min(t_min, p.t);
      t_max = std::max(t_max, p.t);
    }
  for (const StampedPose& p : gt)
    if (!(t_min <= t_max) || (p.t >= t_min - 0.5 && p.t <= t_max + 0.5))
      d.groundtruth.push_back(p.world_from_cam.translation());
  d.t0 = !est.empty() ? est.front().t : !odo.empty() ? odo.front().t : 0.0;

  std::optional<Alignment> est_alignment;
  std::vector<PoseError> est_per_pose;
  EvalOptions est_options = OptionsOf(d.eval.is_object() ? d.eval : d.manifest.metrics);
  if (d.has_groundtruth && !est.empty()) {
    est_alignment = AlignmentFromJson(d.eval);
    est_per_pose = PerPoseFromJson(d.eval);
    if (!est_alignment || est_per_pose.empty()) {  // an older eval.json: evaluate here, the same way
      try {
        const TrajectoryMetrics m = EvaluateTrajectory(gt, est, est_options);
        est_alignment = FromMetrics(m);
        est_per_pose = m.ate_per_pose;
      } catch (const Error& e) {
        d.notes.push_back(std::string("trajectory.txt: ") + e.what());
      }
    }
  }
  d.estimate = MakePlot(est, est_alignment, est_per_pose, d.has_groundtruth);

  std::optional<Alignment> odo_alignment;
  std::vector<PoseError> odo_per_pose;
  const EvalOptions odo_options = OptionsOf(d.manifest.metrics_odometry);
  if (d.has_groundtruth && !odo.empty()) {
    try {  // its own alignment, the one its metrics (run.json metrics_odometry) were computed with
      const TrajectoryMetrics m = EvaluateTrajectory(gt, odo, odo_options);
      odo_alignment = FromMetrics(m);
      odo_per_pose = m.ate_per_pose;
    } catch (const Error& e) {
      d.notes.push_back(std::string("odometry.txt: ") + e.what());
    }
  }
  d.odometry = MakePlot(odo, odo_alignment, odo_per_pose, d.has_groundtruth);

  if (est_alignment)
    FillSeries(est_per_pose, RelativePoseErrors(gt, est, est_options, est_alignment->scale), d.t0, &d.ate,
               &d.rpe_trans, &d.rpe_rot);
  if (odo_alignment)
    FillSeries(odo_per_pose, RelativePoseErrors(gt, odo, odo_options, odo_alignment->scale), d.t0, &d.ate_odometry,
               &d.rpe_trans_odometry, &d.rpe_rot_odometry);
  LoadMesh(&d, embed_mesh, max_mesh_bytes);
  return d;
}

}  // namespace recon::report
