#include "stages/registration/pair_vote.h"

#include <algorithm>

namespace recon {
namespace {

// A vote estimate from one of the pair's vision estimates. An estimate whose estimator recorded no
// quality counts as quality 0: it can agree with others but never be a fallback on its own.
std::optional<Estimate> FromPair(const std::optional<PairEstimate>& p, const char* source) {
  if (!p || !p->ok) return std::nullopt;
  return Estimate{p->T_i_j, p->information, source, std::clamp(p->quality.value_or(0.0), 0.0, 1.0)};
}

}  // namespace

VisionEstimates VisionEstimatesOf(const Edge& pair) {
  VisionEstimates out;
  out.e2d = FromPair(SubEstimate(pair, "2d"), "2d");
  out.e3d = FromPair(SubEstimate(pair, "3d"), "3d");
  return out;
}

PairDecision DecidePair(const Edge& pair, const ImuPairEstimate& imu, double gap_seconds, const VoteOptions& options) {
  const VisionEstimates vision = VisionEstimatesOf(pair);
  std::optional<Estimate> e_imu;
  if (imu.ok) {
    // With vision the IMU votes but adds no information to the fused estimate. Its translation rests on
    // a velocity taken from the vision poses (not independent of them), and its rotation's per-pair
    // covariance cannot say that the gyro-bias error is the same in every pair: fused into every step
    // it made the chain ~10x over-confident in rotation over a lap, and the pose graph then switched off
    // correct loops (SyntheticLoopTest: precision 0.65). Alone (bridging) it keeps its information.
    const bool with_vision = vision.e2d || vision.e3d;
    e_imu = Estimate{imu.T_i_j, with_vision ? Information6::Zero() : imu.information, "imu", 1};
  }
  PairDecision d;
  d.vote = Vote(vision.e2d, vision.e3d, e_imu, gap_seconds, options);
  for (const std::string& s : d.vote.used) d.uses_vision = d.uses_vision || s == "2d" || s == "3d";
  d.uses_vision = d.vote.ok && d.uses_vision;
  d.trusted = d.uses_vision && (d.vote.rule == "all_agree" || d.vote.rule.rfind("drop_", 0) == 0) &&
              d.vote.used.size() >= 2;
  std::vector<Estimate> used_vision;
  for (const std::string& s : d.vote.used) {
    if (s == "2d" && vision.e2d) used_vision.push_back(*vision.e2d);
    if (s == "3d" && vision.e3d) used_vision.push_back(*vision.e3d);
  }
  if (!used_vision.empty()) d.vision_T_i_j = Fuse(used_vision).T_i_j;
  return d;
}

void RecordDecision(const PairDecision& decision, const ImuPairEstimate& imu, Edge* edge) {
  const VoteResult& v = decision.vote;
  edge->vote = VoteRecord{v.ok, v.rule, v.reason, v.used, decision.uses_vision, decision.trusted, v.T_i_j,
                          v.information};
  ImuRecord r;
  r.ok = imu.ok;
  r.reason = imu.reason;
  if (imu.ok) {
    r.T_i_j = imu.T_i_j;
    r.velocity_i = imu.velocity_i;
  }
  edge->imu = r;
}

}  // namespace recon
