#include "pipeline/core/edge.h"

#include <stdexcept>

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

nlohmann::json EdgeToJson(const Edge& e) {
  return {{"i", e.i},           {"j", e.j},           {"t_i", e.t_i},         {"t_j", e.t_j},           {"type", e.type},       {"method", e.method},
          {"ok", e.ok},         {"reason", e.reason}, {"T_i_j", IsometryToJson(e.T_i_j)},
          {"information", InformationToJson(e.information)}, {"inliers", e.inliers}, {"rmse", e.rmse},
          {"diagnostics", e.diagnostics}};
}

Edge EdgeFromJson(const nlohmann::json& j) {
  try {
    Edge e;
    e.i = j.at("i").get<int>();
    e.j = j.at("j").get<int>();
    e.t_i = j.value("t_i", 0.0);
    e.t_j = j.value("t_j", 0.0);
    e.type = j.at("type").get<std::string>();
    e.method = j.at("method").get<std::string>();
    e.ok = j.at("ok").get<bool>();
    e.reason = j.at("reason").get<std::string>();
    e.T_i_j = IsometryFromJson(j.at("T_i_j"));
    e.information = InformationFromJson(j.at("information"));
    e.inliers = j.at("inliers").get<int>();
    e.rmse = j.at("rmse").get<double>();
    e.diagnostics = j.value("diagnostics", nlohmann::json::object());
    return e;
  } catch (const nlohmann::json::exception& ex) {
    throw std::runtime_error(std::string("malformed edge record: ") + ex.what());
  }
}

}  // namespace recon
