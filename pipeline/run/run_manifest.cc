#include "pipeline/run/run_manifest.h"

#include <fmt/format.h>

#include <cmath>
#include <stdexcept>

#include "pipeline/manifest/run_layout.h"

namespace recon {

nlohmann::json StageStatsToJson(const StageStats& s) { return StageRecordToJson(s); }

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
    out += fmt::format("  {:<14}{:>7}{:>7}{:>10}{:>9}{:>8}{:>9.2f}s\n", s.name, s.items, s.hits, s.computed, s.damaged,
                       s.failed, s.seconds);
  out += fmt::format("  {:<14}{:>50.2f}s", "total", total_seconds);
  return out;
}

namespace {

// The manifest the runner built as JSON, as the typed RunManifest, checked to write back the same.
RunManifest Typed(const std::filesystem::path& file, const nlohmann::json& manifest) {
  const RunManifest typed = RunManifestFromJson(manifest, file.string());
  const nlohmann::json written = ToJson(typed);
  if (written.dump() != manifest.dump()) {
    // Name the first key that the typed manifest drops or writes differently.
    std::string key = "?";
    for (const auto& [k, v] : manifest.items())
      if (!written.contains(k) || written[k].dump() != v.dump()) {
        key = k;
        break;
      }
    if (key == "?")
      for (const auto& [k, v] : written.items())
        if (!manifest.contains(k)) {
          key = k;
          break;
        }
    throw std::logic_error(fmt::format("run.json: \"{}\" would not be written as given: RunManifest "
                                       "(pipeline/manifest/run_manifest.h) does not carry it that way",
                                       key));
  }
  return typed;
}

}  // namespace

void WriteRunManifest(const std::filesystem::path& run_dir, const nlohmann::json& manifest) {
  WriteRunManifest(run_dir, Typed(run_dir / kRunManifestName, manifest));
}

void WriteFailedRunManifest(const std::filesystem::path& dir, const nlohmann::json& manifest) {
  WriteFailedRunManifest(dir, Typed(dir / kFailedManifestName, manifest));
}

}  // namespace recon
