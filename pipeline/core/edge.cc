#include "pipeline/core/edge.h"

#include <stdexcept>
#include <utility>

namespace recon {

nlohmann::json IsometryToJson(const Eigen::Isometry3d& T) {
  nlohmann::json out = nlohmann::json::array();
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) out.push_back(T.matrix()(r, c));
  return out;
}

Eigen::Isometry3d IsometryFromJson(const nlohmann::json& j) {
  if (!j.is_array() || j.size() != 16) throw std::runtime_error("expected a 4x4 matrix as 16 numbers");
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) T.matrix()(r, c) = j[static_cast<size_t>(r * 4 + c)].get<double>();
  return T;
}

nlohmann::json InformationToJson(const Information6& info) {
  nlohmann::json out = nlohmann::json::array();
  for (int r = 0; r < 6; ++r)
    for (int c = 0; c < 6; ++c) out.push_back(info(r, c));
  return out;
}

Information6 InformationFromJson(const nlohmann::json& j) {
  if (!j.is_array() || j.size() != 36) throw std::runtime_error("information must have 36 numbers");
  Information6 info;
  for (int r = 0; r < 6; ++r)
    for (int c = 0; c < 6; ++c) info(r, c) = j[static_cast<size_t>(r * 6 + c)].get<double>();
  return info;
}

namespace {

// The quality an estimator records in its diagnostics: 2D "inlier_ratio", 3D "fitness".
std::optional<double> QualityIn(const std::string& method, bool ok, const nlohmann::json& diagnostics) {
  const char* key = method == "2d" ? "inlier_ratio" : method == "3d" ? "fitness" : nullptr;
  if (!ok || key == nullptr || !diagnostics.is_object() || !diagnostics.contains(key) ||
      !diagnostics[key].is_number())
    return std::nullopt;
  return diagnostics[key].get<double>();
}

// The note CombineEstimates writes starts with what happened: its JSON form ("path") says which case.
Combination CombinationOf(const std::string& note) {
  const auto starts = [&](const char* prefix) { return note.rfind(prefix, 0) == 0; };
  if (starts(kCombinationAgree)) return Combination::kAgree;
  if (starts(kCombinationDisagree)) return Combination::kDisagree;
  if (starts("3d failed")) return Combination::kOnly2d;
  if (starts("2d failed")) return Combination::kOnly3d;
  if (starts("both failed")) return Combination::kBothFailed;
  return Combination::kNone;
}

nlohmann::json VoteToJson(const VoteRecord& v) {
  return {{"ok", v.ok},
          {"rule", v.rule},
          {"reason", v.reason},
          {"used", v.used},
          {"uses_vision", v.uses_vision},
          {"trusted", v.trusted},
          {"T_i_j", IsometryToJson(v.T_i_j)},
          {"information", InformationToJson(v.information)}};
}

VoteRecord VoteFromJson(const nlohmann::json& j) {
  VoteRecord v;
  v.ok = j.at("ok").get<bool>();
  v.rule = j.at("rule").get<std::string>();
  v.reason = j.at("reason").get<std::string>();
  v.used = j.at("used").get<std::vector<std::string>>();
  v.uses_vision = j.at("uses_vision").get<bool>();
  v.trusted = j.at("trusted").get<bool>();
  v.T_i_j = IsometryFromJson(j.at("T_i_j"));
  v.information = InformationFromJson(j.at("information"));
  return v;
}

nlohmann::json ImuToJson(const ImuRecord& r) {
  nlohmann::json j = {{"ok", r.ok}, {"reason", r.reason}};
  if (r.ok) {
    j["T_i_j"] = IsometryToJson(r.T_i_j);
    j["velocity_i"] = {r.velocity_i.x(), r.velocity_i.y(), r.velocity_i.z()};
  }
  return j;
}

ImuRecord ImuFromJson(const nlohmann::json& j) {
  ImuRecord r;
  r.ok = j.at("ok").get<bool>();
  r.reason = j.at("reason").get<std::string>();
  if (r.ok) {
    r.T_i_j = IsometryFromJson(j.at("T_i_j"));
    const auto v = j.at("velocity_i").get<std::vector<double>>();
    if (v.size() != 3) throw std::runtime_error("velocity_i must have 3 numbers");
    r.velocity_i = Eigen::Vector3d(v[0], v[1], v[2]);
  }
  return r;
}

}  // namespace

PairEstimate EstimateOf(const Edge& e) {
  PairEstimate p;
  p.ok = e.ok;
  p.method = e.method;
  p.reason = e.reason;
  p.T_i_j = e.T_i_j;
  p.information = e.information;
  p.inliers = e.inliers;
  p.rmse = e.rmse;
  p.quality = e.quality;
  p.diagnostics = e.diagnostics;
  return p;
}

std::optional<PairEstimate> SubEstimate(const Edge& edge, const std::string& method) {
  const std::optional<PairEstimate>& sub = method == "2d" ? edge.estimate_2d : edge.estimate_3d;
  if (edge.estimate_2d || edge.estimate_3d) return sub;
  if (edge.method == method) return EstimateOf(edge);
  return std::nullopt;
}

nlohmann::json PairEstimateToJson(const PairEstimate& e) {
  return {{"ok", e.ok},
          {"reason", e.reason},
          {"method", e.method},
          {"T_i_j", IsometryToJson(e.T_i_j)},
          {"information", InformationToJson(e.information)},
          {"inliers", e.inliers},
          {"rmse", e.rmse},
          {"diagnostics", e.diagnostics}};
}

PairEstimate PairEstimateFromJson(const nlohmann::json& j) {
  PairEstimate e;
  e.ok = j.at("ok").get<bool>();
  e.reason = j.at("reason").get<std::string>();
  e.method = j.at("method").get<std::string>();
  e.T_i_j = IsometryFromJson(j.at("T_i_j"));
  e.information = InformationFromJson(j.at("information"));
  e.inliers = j.at("inliers").get<int>();
  e.rmse = j.at("rmse").get<double>();
  e.diagnostics = j.value("diagnostics", nlohmann::json::object());
  e.quality = QualityIn(e.method, e.ok, e.diagnostics);
  return e;
}

nlohmann::json EdgeToJson(const Edge& e) {
  nlohmann::json d = e.diagnostics.is_object() ? e.diagnostics : nlohmann::json::object();
  if (e.combination != Combination::kNone) d["path"] = e.combination_note;
  if (e.estimate_2d) d["2d"] = PairEstimateToJson(*e.estimate_2d);
  if (e.estimate_3d) d["3d"] = PairEstimateToJson(*e.estimate_3d);
  if (e.vote) d["vote"] = VoteToJson(*e.vote);
  if (e.imu) d["imu"] = ImuToJson(*e.imu);
  return {{"i", e.i},           {"j", e.j},           {"t_i", e.t_i},         {"t_j", e.t_j},           {"type", e.type},       {"method", e.method},
          {"ok", e.ok},         {"reason", e.reason}, {"T_i_j", IsometryToJson(e.T_i_j)},
          {"information", InformationToJson(e.information)}, {"inliers", e.inliers}, {"rmse", e.rmse},
          {"diagnostics", d}};
}

Edge EdgeFromJson(const nlohmann::json& j) {
  try {
    Edge e;
    e.i = j.at("i").get<int>();
    e.j = j.at("j").get<int>();
    e.t_i = j.value("t_i", 0.0);
    e.t_j = j.value("t_j", 0.0);
    e.type = j.at("type").get<std::string>();
    // The estimate's own fields are those of a PairEstimate.
    PairEstimate own = PairEstimateFromJson(j);
    e.method = std::move(own.method);
    e.ok = own.ok;
    e.reason = std::move(own.reason);
    e.T_i_j = own.T_i_j;
    e.information = own.information;
    e.inliers = own.inliers;
    e.rmse = own.rmse;
    e.diagnostics = std::move(own.diagnostics);
    e.quality = own.quality;
    nlohmann::json& d = e.diagnostics;
    if (d.is_object()) {
      if (d.contains("path")) {
        e.combination_note = d["path"].get<std::string>();
        e.combination = CombinationOf(e.combination_note);
        if (e.combination == Combination::kNone) throw std::runtime_error("unknown combination: " + e.combination_note);
        d.erase("path");
      }
      if (d.contains("2d")) e.estimate_2d = PairEstimateFromJson(d["2d"]), d.erase("2d");
      if (d.contains("3d")) e.estimate_3d = PairEstimateFromJson(d["3d"]), d.erase("3d");
      if (d.contains("vote")) e.vote = VoteFromJson(d["vote"]), d.erase("vote");
      if (d.contains("imu")) e.imu = ImuFromJson(d["imu"]), d.erase("imu");
    }
    return e;
  } catch (const nlohmann::json::exception& ex) {
    throw std::runtime_error(std::string("malformed edge record: ") + ex.what());
  }
}

}  // namespace recon
