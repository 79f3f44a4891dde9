// Accuracy in a saved map's frame: a map run's trajectory is aligned to its own ground truth once,
// and that alignment is then applied unchanged to a session localised in the map, so the error of
// the localised session includes every error of being placed in the map (nothing is re-fitted to it).
//
// The alignment uses the poses' orientations as well as their positions. Positions alone leave the
// rotation about their main axis unobservable when a trajectory is close to a straight line (a
// handheld sweep: the fr3/teddy first half has singular values 3.49, 0.12, 0.08 m), and that rotation
// multiplies every lever arm of a session placed further away (4.7 degrees of it on fr3/teddy).
#pragma once

#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include <vector>

#include "pipeline/core/camera.h"
#include "pipeline/eval/trajectory_metrics.h"

namespace recon {

// The rigid gt_from_est minimising Σ |p_gt - (R p_est + t)|² + d² Σ |R_gt - R R_est|²_F over the
// associated poses (|dt| <= max_dt): a camera's orientation error counts as the displacement it
// causes at the viewing distance d (a point seen d metres away moves by about d θ). Closed form: the
// SVD of the cross-covariance of the centred positions plus d² Σ R_gt R_est^T (Horn 1987; Umeyama 1991
// for the reflection guard). Throws InputError when fewer than 3 poses associate.
Similarity AlignPoses(const std::vector<StampedPose>& groundtruth, const std::vector<StampedPose>& estimate,
                      double max_dt, double view_distance_m);

// The errors of `estimate` after `gt_from_est` (not fitted to it): per associated pose the translation
// error |p_gt - (R p + t)| and the rotation error angle(R_gt^T R R_est). JSON: "associated", "rmse_m",
// "median_m", "max_m", "median_rotation_deg".
nlohmann::json ErrorsInFrame(const std::vector<StampedPose>& groundtruth, const std::vector<StampedPose>& estimate,
                             const Similarity& gt_from_est, double max_dt);

}  // namespace recon
