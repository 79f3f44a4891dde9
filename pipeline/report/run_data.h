// What a report shows, read from a run folder: run.json and the side files, the trajectories aligned
// to the ground truth with the evaluation's own alignment, and per-pose / per-pair errors over time.
#pragma once

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include <cstddef>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "pipeline/core/camera.h"
#include "pipeline/eval/trajectory_metrics.h"
#include "pipeline/manifest/run_manifest.h"

namespace recon::report {

// Values over time; t in seconds since the run's first estimate pose.
struct TimeSeries {
  std::vector<double> t, value;
};

// A trajectory's positions for plots: in the ground-truth frame when `aligned`, else as estimated.
struct PlotTrajectory {
  std::vector<double> t;                  // absolute timestamps, s (ascending)
  std::vector<Eigen::Vector3d> position;  // m
  std::vector<double> error_m;            // ATE of each pose, m (NaN: no ground-truth partner); empty without gt
  bool aligned = false;

  // Index of the pose nearest in time to `t` (size() when empty).
  size_t Nearest(double t) const;
};

// The relative pose error of one pair (i, j ≈ i + Δ) of associated poses.
struct RpePair {
  double t = 0;        // t_i, absolute, s
  double trans_m = 0;  // translational error, m
  double rot_deg = 0;  // rotational error, degrees
};

// Everything the sections draw on.
struct RunData {
  std::filesystem::path run_dir;
  RunManifest manifest;                           // run.json
  nlohmann::json run;                             // the same as written (the sections show its open-ended parts)
  nlohmann::json eval, edges, loops, pose_graph;  // side files; null when absent or unreadable
  std::vector<std::string> notes;                 // what was missing or unreadable, for the page

  bool has_groundtruth = false;
  std::filesystem::path groundtruth_path;
  double t0 = 0;                          // first estimate timestamp, s: time axes start here
  std::vector<Eigen::Vector3d> groundtruth;  // ground-truth positions, m
  PlotTrajectory estimate, odometry;      // optimised (trajectory.txt) and unoptimised (odometry.txt)
  TimeSeries ate, ate_odometry;           // per-pose ATE, m
  TimeSeries rpe_trans, rpe_trans_odometry;  // per-pair RPE, m
  TimeSeries rpe_rot, rpe_rot_odometry;      // per-pair RPE, degrees

  std::optional<std::string> mesh_glb;  // the bytes of the run's mesh (.glb), when present and embedded
  std::string mesh_file;                // its file name ("" when the run has none)
  std::string mesh_note;                // why there is no 3D view, when there is none
};

// Reads a run folder. Throws InputError when run.json is missing or malformed; everything else that
// is missing becomes a note. `embed_mesh` / `max_mesh_bytes` as in ReportOptions.
RunData LoadRunData(const std::filesystem::path& run_dir, bool embed_mesh, size_t max_mesh_bytes);

// The alignment gt ≈ scale · gt_from_est · p of an eval JSON object ("gt_from_est" as
// {"quaternion_xyzw", "translation"}, or 16 numbers row-major, or 4 rows of 4; "scale", default 1).
// std::nullopt when absent or malformed.
struct Alignment {
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();
  double scale = 1.0;
  Eigen::Vector3d Apply(const Eigen::Vector3d& p) const { return scale * (rotation * p) + translation; }
};
std::optional<Alignment> AlignmentFromJson(const nlohmann::json& eval);

// Per-pair RPE with the TUM / trajeval.py pair rule that EvaluateTrajectory uses (associate, then j
// nearest in time to t_i + Δ, stop at the first i whose t_i + Δ lies past the last pose, skip j <= i),
// so that the RMSE of the series is the metric's rpe_trans_m.rmse. `scale` multiplies the estimate's
// relative translations (Sim3 runs).
std::vector<RpePair> RelativePoseErrors(const std::vector<StampedPose>& groundtruth,
                                        const std::vector<StampedPose>& estimate, const EvalOptions& options,
                                        double scale);

}  // namespace recon::report
