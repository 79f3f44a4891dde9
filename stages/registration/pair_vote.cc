#include "stages/registration/pair_vote.h"

#include <algorithm>

namespace recon {
namespace {

// An estimate from an EdgeSummary (register_3d.h) or an edge's own fields.
std::optional<Estimate> FromSummary(const nlohmann::json& s, const char* source, const char* quality_key) {
  if (!s.is_object() || !s.value("ok", false) || !s.contains("information")) return std::nullopt;
  Estimate e;
  e.T_i_j = IsometryFromJson(s.at("T_i_j"));
  e.information = InformationFromJson(s.at("information"));
  e.source = source;
  const nlohmann::json& d = s.value("diagnostics", nlohmann::json::object());
  e.quality = std::clamp(d.value(quality_key, 1.0), 0.0, 1.0);
  return e;
}

std::optional<Estimate> FromEdge(const Edge& edge, const char* source, const char* quality_key) {
  if (!edge.ok) return std::nullopt;
  Estimate e;
  e.T_i_j = edge.T_i_j;
  e.information = edge.information;
  e.source = source;
  e.quality = std::clamp(edge.diagnostics.value(quality_key, 1.0), 0.0, 1.0);
  return e;
}

}  // namespace

VisionEstimates VisionEstimatesOf(const Edge& pair) {
  VisionEstimates out;
  if (pair.diagnostics.contains("2d") || pair.diagnostics.contains("3d")) {
    out.e2d = FromSummary(pair.diagnostics.value("2d", nlohmann::json()), "2d", "inlier_ratio");
    out.e3d = FromSummary(pair.diagnostics.value("3d", nlohmann::json()), "3d", "fitness");
  } else if (pair.method == "3d") {
    out.e3d = FromEdge(pair, "3d", "fitness");
  } else {
    out.e2d = FromEdge(pair, "2d", "inlier_ratio");
  }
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
  edge->diagnostics["vote"] = {{"ok", v.ok},
                               {"rule", v.rule},
                               {"reason", v.reason},
                               {"used", v.used},
                               {"uses_vision", decision.uses_vision},
                               {"trusted", decision.trusted},
                               {"T_i_j", IsometryToJson(v.T_i_j)},
                               {"information", InformationToJson(v.information)}};
  nlohmann::json j = {{"ok", imu.ok}, {"reason", imu.reason}};
  if (imu.ok) {
    j["T_i_j"] = IsometryToJson(imu.T_i_j);
    j["velocity_i"] = {imu.velocity_i.x(), imu.velocity_i.y(), imu.velocity_i.z()};
  }
  edge->diagnostics["imu"] = j;
}

}  // namespace recon
