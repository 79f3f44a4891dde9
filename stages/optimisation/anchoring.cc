#include "stages/optimisation/anchoring.h"

#include "pipeline/core/rigid.h"

namespace recon {

std::vector<StampedPose> AnchorToKeyframes(const std::vector<StampedPose>& trajectory,
                                           const std::vector<KeyframeCorrection>& keyframes) {
  std::vector<StampedPose> out = trajectory;
  if (keyframes.empty()) return out;
  std::vector<Eigen::Isometry3d> correction;
  correction.reserve(keyframes.size());
  for (const KeyframeCorrection& k : keyframes) correction.push_back(k.after * k.before.inverse());
  size_t n = 0;  // keyframes[n] is the last keyframe at or before frame k
  for (size_t k = 0; k < out.size(); ++k) {
    while (n + 1 < keyframes.size() && keyframes[n + 1].position <= k) ++n;
    const Eigen::Isometry3d& T = trajectory[k].world_from_cam;
    if (k <= keyframes[n].position || n + 1 == keyframes.size()) {
      out[k].world_from_cam = correction[n] * T;  // at or before the first keyframe, at or after the last
      continue;
    }
    const double ta = trajectory[keyframes[n].position].t, tb = trajectory[keyframes[n + 1].position].t;
    const double s = tb > ta ? (trajectory[k].t - ta) / (tb - ta) : 0.0;
    Eigen::Isometry3d pose = InterpolateSE3(correction[n] * T, correction[n + 1] * T, s);
    pose.linear() = Eigen::Quaterniond(pose.linear()).normalized().toRotationMatrix();
    out[k].world_from_cam = pose;
  }
  return out;
}

}  // namespace recon
