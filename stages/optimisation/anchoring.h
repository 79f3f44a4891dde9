// Every frame's pose from corrected keyframes. The optimisation and the bundle
// adjustment move only keyframes; a frame between two keyframes is re-anchored
// to both (its odometry pose relative to each, carried by that keyframe's
// correction) and the two anchored poses are blended along the SE(3) geodesic
// by the frame's time between them. Taking the earlier keyframe's correction
// alone would make the trajectory jump at every keyframe by the difference of
// two neighbouring corrections.
#pragma once

#include <Eigen/Geometry>

#include <cstddef>
#include <vector>

#include "pipeline/core/camera.h"

namespace recon {

// One corrected keyframe: its index into the trajectory, its pose before and
// after the correction.
struct KeyframeCorrection {
  size_t position = 0;
  Eigen::Isometry3d before = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d after = Eigen::Isometry3d::Identity();
};

// `trajectory` with each frame re-anchored: frames before the first keyframe
// take its correction, frames after the last take the last one's, frames
// between keyframes a and b (positions ascending) get InterpolateSE3(C_a T, C_b
// T, (t - t_a) / (t_b - t_a)) with C = after * before^-1. A keyframe itself
// ends exactly at C T (its `after` when `before` is its trajectory pose). Empty
// `keyframes`: unchanged.
std::vector<StampedPose> AnchorToKeyframes(const std::vector<StampedPose>& trajectory,
                                           const std::vector<KeyframeCorrection>& keyframes);

}  // namespace recon
