// Trajectory accuracy against ground truth: ATE and RPE as defined by the TUM RGB-D benchmark
// (DESIGN.md "Evaluation definitions"), computed exactly as ../shared/tools/trajeval.py does so that
// `recon eval` and the independent reference agree to 1e-6.
#pragma once

#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include <cstddef>
#include <optional>
#include <string>
#include <vector>

#include "pipeline/config/options.h"
#include "pipeline/core/camera.h"
#include "pipeline/core/association.h"

namespace recon {

// Options of `recon eval`.
struct EvalOptions {
  double max_dt = 0.02;    // association tolerance |t_est - t_gt|, s (TUM default)
  double rpe_delta = 1.0;  // RPE time step Δ, s (TUM default)
  bool sim3 = false;       // also estimate a scale in the alignment (monocular estimates)
  double pair_tolerance_m = 0.05;    // registered pairs within this of the ground truth count as good, m
  double pair_tolerance_deg = 3.0;   // and within this, degrees

  void Describe(OptionVisitor& v);
  void Check() const;
};

// Summary of a set of non-negative errors; std is the population standard deviation (numpy's default).
struct ErrorStats {
  size_t count = 0;
  double rmse = 0, mean = 0, median = 0, std = 0, min = 0, max = 0;
};

// The ATE of one associated estimate pose.
struct PoseError {
  double t = 0;        // estimate timestamp, s
  double error_m = 0;  // |gt - (s R p + t)|, m
};

// Result of EvaluateTrajectory.
struct TrajectoryMetrics {
  size_t associated = 0;         // estimate poses with a ground-truth partner
  size_t estimate_poses = 0;     // all estimate poses given
  size_t groundtruth_poses = 0;  // all ground-truth poses given
  double max_dt_s = 0;           // the options used, for reports
  double rpe_delta_s = 0;
  bool sim3 = false;
  double scale = 1.0;                                         // Sim3 scale (1 for SE3)
  Eigen::Isometry3d gt_from_est = Eigen::Isometry3d::Identity();  // rotation + translation of the alignment
  ErrorStats ate_m;                                           // absolute trajectory error, m
  std::optional<ErrorStats> rpe_trans_m;                      // relative pose error, m (none: no pair Δ apart)
  std::optional<ErrorStats> rpe_rot_deg;                      // relative pose error, degrees
  std::vector<PoseError> ate_per_pose;                        // in estimate-time order, for plots
};

// Associates, aligns (Umeyama: gt ≈ s R est + t) and measures ATE and RPE. Inputs may be unsorted;
// they are sorted by timestamp first. Throws InputError when a trajectory has two poses with the
// same timestamp or fewer than 3 poses associate, and OptionError when the options are invalid.
TrajectoryMetrics EvaluateTrajectory(const std::vector<StampedPose>& groundtruth,
                                     const std::vector<StampedPose>& estimate, const EvalOptions& options);

// The metrics as JSON with trajeval.py's field names ("associated", "scale", "ate_m": {"rmse", ...},
// "rpe_delta_s", "rpe_trans_m", "rpe_rot_deg" (null when empty)), plus "count" in each stats object,
// "max_dt_s", "sim3" and "gt_from_est"; `per_pose` adds "ate_per_pose": {"t": [...], "error_m": [...]}.
nlohmann::json MetricsToJson(const TrajectoryMetrics& metrics, bool per_pose = false);

// Human-readable lines, the same as trajeval.py prints (plus the scale when Sim3 was used).
std::string FormatMetrics(const TrajectoryMetrics& metrics);

// Umeyama (1991) least squares similarity: s, R, t minimising Σ |dst_i - (s R src_i + t)|², eqs. 34-42;
// columns are points. `with_scale` false gives s = 1 (Horn's rigid alignment). Exposed for tests.
struct Similarity {
  double scale = 1.0;
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();
};
Similarity UmeyamaAlignment(const Eigen::Matrix3Xd& src, const Eigen::Matrix3Xd& dst, bool with_scale);

// The relative pose error over one frame, split by where the step ends: at a keyframe, or at any other
// frame. A trajectory whose frames follow corrected keyframes jumps at the keyframes if each frame
// took only the correction of the keyframe before it; both figures then differ. Each step (k-1, k) of
// the time-sorted estimate is compared with the ground truth interpolated at its two times (poses
// more than `max_gap` s apart are not interpolated across; a ground-truth pose within `max_dt` of the
// time is taken instead, for ground truth sampled at the frames only); the error is the translation of
// (gt_{k-1}^-1 gt_k)^-1 (est_{k-1}^-1 est_k), m.
struct StepErrorSplit {
  std::optional<ErrorStats> at_keyframes;  // steps into a keyframe (none: no such step)
  std::optional<ErrorStats> elsewhere;
};
StepErrorSplit OneFrameErrorSplit(const std::vector<StampedPose>& groundtruth, const std::vector<StampedPose>& estimate,
                                  const std::vector<double>& keyframe_times, double max_gap, double max_dt);
// {"at_keyframes": stats or null, "elsewhere": stats or null, "ratio": RMSE at / elsewhere (null unless both)}.
nlohmann::json StepErrorSplitToJson(const StepErrorSplit& split);

// Statistics of a set of errors (median of an even count: mean of the two middle values, as numpy).
ErrorStats ComputeErrorStats(std::vector<double> errors);

}  // namespace recon
