// JSON and text renderings of TrajectoryMetrics (field names and line layout follow trajeval.py).
#include <fmt/format.h>

#include "pipeline/eval/trajectory_metrics.h"

namespace recon {
namespace {

nlohmann::json StatsToJson(const ErrorStats& s) {
  nlohmann::json j;
  j["rmse"] = s.rmse;
  j["mean"] = s.mean;
  j["median"] = s.median;
  j["std"] = s.std;
  j["min"] = s.min;
  j["max"] = s.max;
  j["count"] = s.count;
  return j;
}

nlohmann::json OptionalStatsToJson(const std::optional<ErrorStats>& s) {
  return s ? StatsToJson(*s) : nlohmann::json(nullptr);
}

// "rmse 0.0123  mean 0.0110  ..." with trajeval.py's key order and `decimals` digits.
std::string StatsLine(const ErrorStats& s, int decimals) {
  const std::pair<const char*, double> items[] = {{"rmse", s.rmse}, {"mean", s.mean}, {"median", s.median},
                                                  {"std", s.std},   {"min", s.min},   {"max", s.max}};
  std::string out;
  for (const auto& [name, value] : items) {
    if (!out.empty()) out += "  ";
    out += fmt::format("{} {:.{}f}", name, value, decimals);
  }
  return out;
}

}  // namespace

nlohmann::json MetricsToJson(const TrajectoryMetrics& m, bool per_pose) {
  nlohmann::json j;
  j["associated"] = m.associated;
  j["estimate_poses"] = m.estimate_poses;
  j["groundtruth_poses"] = m.groundtruth_poses;
  j["scale"] = m.scale;
  j["ate_m"] = StatsToJson(m.ate_m);
  j["rpe_delta_s"] = m.rpe_delta_s;
  j["rpe_trans_m"] = OptionalStatsToJson(m.rpe_trans_m);
  j["rpe_rot_deg"] = OptionalStatsToJson(m.rpe_rot_deg);
  j["max_dt_s"] = m.max_dt_s;
  j["sim3"] = m.sim3;
  const Eigen::Quaterniond q(m.gt_from_est.linear());
  const Eigen::Vector3d t = m.gt_from_est.translation();
  j["gt_from_est"] = {{"translation", {t.x(), t.y(), t.z()}}, {"quaternion_xyzw", {q.x(), q.y(), q.z(), q.w()}}};
  if (per_pose) {
    nlohmann::json ts = nlohmann::json::array(), errors = nlohmann::json::array();
    for (const PoseError& e : m.ate_per_pose) {
      ts.push_back(e.t);
      errors.push_back(e.error_m);
    }
    j["ate_per_pose"] = {{"t", ts}, {"error_m", errors}};
  }
  return j;
}

std::string FormatMetrics(const TrajectoryMetrics& m) {
  std::string out = fmt::format("associated {}/{} estimate poses ({} ground truth)\n", m.associated,
                                m.estimate_poses, m.groundtruth_poses);
  if (m.sim3) out += fmt::format("scale {:.6f}\n", m.scale);
  out += "ATE  m   " + StatsLine(m.ate_m, 4) + "\n";
  if (m.rpe_trans_m) out += "RPE  m   " + StatsLine(*m.rpe_trans_m, 4) + "\n";
  if (m.rpe_rot_deg) out += "RPE  deg " + StatsLine(*m.rpe_rot_deg, 3) + "\n";
  return out;
}

nlohmann::json StepErrorSplitToJson(const StepErrorSplit& split) {
  nlohmann::json j = {{"at_keyframes", OptionalStatsToJson(split.at_keyframes)},
                      {"elsewhere", OptionalStatsToJson(split.elsewhere)},
                      {"ratio", nullptr}};
  if (split.at_keyframes && split.elsewhere && split.elsewhere->rmse > 0)
    j["ratio"] = split.at_keyframes->rmse / split.elsewhere->rmse;
  return j;
}

}  // namespace recon
