#include "pipeline/run/run_manifest.h"

#include <fmt/format.h>

#include <cmath>

#include "pipeline/core/error.h"
#include "pipeline/core/fs.h"

namespace recon {

nlohmann::json StageStatsToJson(const StageStats& s) {
  nlohmann::json failures = nlohmann::json::array();
  for (const auto& f : s.failures) failures.push_back({{"item", f.item}, {"label", f.label}, {"reason", f.reason}});
  return {{"name", s.stage},       {"version", s.version},   {"items", s.items},
          {"hits", s.hits},        {"computed", s.computed}, {"damaged", s.damaged},
          {"forced", s.forced},    {"failed", s.failed},     {"seconds", s.seconds},
          {"compute_seconds", s.compute_seconds},            {"digest", s.digest},
          {"keys", s.keys},        {"labels", s.labels},     {"failures", failures},
          {"summary", s.summary}};
}

nlohmann::json FrameTimingsToJson(const std::map<std::string, std::vector<double>>& seconds, size_t frames) {
  auto ms = [](double s) { return std::round(s * 1e6) / 1e3; };  // microsecond resolution
  std::vector<double> total(frames, 0.0);
  nlohmann::json stages = nlohmann::json::object();
  for (const auto& [stage, per_frame] : seconds) {
    nlohmann::json row = nlohmann::json::array();
    for (size_t f = 0; f < frames; ++f) {
      const double s = f < per_frame.size() ? per_frame[f] : 0.0;
      total[f] += s;
      row.push_back(ms(s));
    }
    stages[stage] = std::move(row);
  }
  nlohmann::json all = nlohmann::json::array();
  for (double s : total) all.push_back(ms(s));
  return {{"unit", "ms of compute per frame (thread time)"}, {"frames", frames}, {"stages", std::move(stages)},
          {"total", std::move(all)}};
}

std::string FormatStageTable(const std::vector<StageStats>& stats, double total_seconds) {
  std::string out = fmt::format("  {:<14}{:>7}{:>7}{:>10}{:>9}{:>8}{:>10}\n", "stage", "items", "hits", "computed",
                                "damaged", "failed", "time");
  for (const StageStats& s : stats)
    out += fmt::format("  {:<14}{:>7}{:>7}{:>10}{:>9}{:>8}{:>9.2f}s\n", s.stage, s.items, s.hits, s.computed, s.damaged,
                       s.failed, s.seconds);
  out += fmt::format("  {:<14}{:>50.2f}s", "total", total_seconds);
  return out;
}

void WriteRunManifest(const std::filesystem::path& run_dir, const nlohmann::json& manifest) {
  CreateDirectories(run_dir);
  WriteFileAtomic(run_dir / "run.json", manifest.dump(1) + "\n");
}

nlohmann::json ReadRunManifest(const std::filesystem::path& run_dir) {
  const std::filesystem::path file = run_dir / "run.json";
  const nlohmann::json j = nlohmann::json::parse(ReadInputFile(file), nullptr, false);
  if (j.is_discarded() || !j.is_object()) throw InputError(file.string() + ": not a valid run manifest (JSON)");
  return j;
}

}  // namespace recon
