#include <CLI/CLI.hpp>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <cstdio>
#include <algorithm>
#include <filesystem>
#include <iterator>
#include <map>
#include <optional>

#include "pipeline/cli/commands.h"
#include "pipeline/core/error.h"
#include "pipeline/core/fs.h"
#include "pipeline/manifest/run_manifest.h"
#include "pipeline/run/gc.h"
#include "pipeline/run/run_folder.h"

namespace recon {
namespace {

namespace fs = std::filesystem;

struct CacheSummary {
  size_t entries = 0;
  uintmax_t bytes = 0;
  size_t in_progress = 0;  // .tmp folders: writers running now, or killed ones
};

CacheSummary SummariseStage(const fs::path& stage_dir) {
  CacheSummary s;
  std::error_code ec;
  for (const auto& prefix : fs::directory_iterator(stage_dir, ec)) {
    const std::string n = prefix.path().filename().string();
    if (n == ".tmp") {
      s.in_progress += static_cast<size_t>(
          std::distance(fs::directory_iterator(prefix.path(), ec), fs::directory_iterator()));
      continue;
    }
    if (n.size() != 2 || !prefix.is_directory()) continue;
    for (const auto& entry : fs::directory_iterator(prefix.path(), ec)) {
      if (!fs::exists(entry.path() / "manifest.json")) continue;
      ++s.entries;
      for (const auto& f : fs::directory_iterator(entry.path(), ec))
        if (f.is_regular_file()) s.bytes += f.file_size(ec);
    }
  }
  return s;
}

std::string Size(uintmax_t b) {
  if (b < 1024 * 1024) return fmt::format("{:.1f} KiB", b / 1024.0);
  if (b < 1024ull * 1024 * 1024) return fmt::format("{:.1f} MiB", b / (1024.0 * 1024));
  return fmt::format("{:.2f} GiB", b / (1024.0 * 1024 * 1024));
}

}  // namespace

Action AddInspectCommand(CLI::App* app, Logger*) {
  auto work = std::make_shared<std::string>("recon_work");
  auto json = std::make_shared<bool>(false);
  auto run = std::make_shared<std::string>();
  app->add_option("work", *work, "work directory (as given to recon run --work)")->capture_default_str();
  app->add_option("--run", *run, "show one run's stages in detail");
  app->add_flag("--json", *json, "print JSON");
  return [work, json, run]() {
    const fs::path root(*work);
    if (!fs::is_directory(root)) throw InputError(root.string() + ": work directory does not exist");
    nlohmann::json out = {{"work", root.string()}, {"cache", nlohmann::json::object()}, {"runs", nlohmann::json::array()}};
    std::error_code ec;
    std::vector<fs::path> stages;
    for (const auto& d : fs::directory_iterator(root / "cache", ec))
      if (d.is_directory() && d.path().filename().string().front() != '.') stages.push_back(d.path());  // not .leases
    std::sort(stages.begin(), stages.end());
    std::string text = fmt::format("work directory {}\ncache:\n", root.string());
    for (const fs::path& s : stages) {
      const CacheSummary c = SummariseStage(s);
      out["cache"][s.filename().string()] = {{"entries", c.entries}, {"bytes", c.bytes}, {"in_progress", c.in_progress}};
      text += fmt::format("  {:<14} {:>7} entries  {:>11}{}\n", s.filename().string(), c.entries, Size(c.bytes),
                          c.in_progress ? fmt::format("  ({} unfinished)", c.in_progress) : "");
    }
    // Disk per frame: the whole cache over the frames it holds (decode entries, one per frame), and
    // below, each run's own entries over its frames.
    std::map<std::string, uint64_t> entry_bytes;
    uint64_t total_bytes = 0;
    size_t decoded_frames = 0;
    for (const CacheEntryInfo& e : ListCacheEntries(root / "cache")) {
      entry_bytes[e.stage + "/" + e.key] = e.bytes;
      total_bytes += e.bytes;
      decoded_frames += e.stage == "decode";
    }
    out["cache_bytes"] = total_bytes;
    out["cache_frames"] = decoded_frames;
    if (decoded_frames > 0) {
      out["cache_mb_per_frame"] = total_bytes / 1e6 / static_cast<double>(decoded_frames);
      text += fmt::format("  {:<14} {:>7} frames   {:>11}  {:.2f} MB per frame\n", "total", decoded_frames,
                          Size(total_bytes), out["cache_mb_per_frame"].get<double>());
    }
    text += "runs:\n";
    for (const RunListing& r : ListRuns(root / "runs")) {
      if (!run->empty() && r.name != *run) continue;
      nlohmann::json item = {{"name", r.name}};
      std::string line;
      if (r.complete) {
        const RunManifest m = ReadRunManifest(*r.complete);
        const std::string status = m.status.empty() ? "?" : m.status;
        const size_t frames = m.frames_used.value_or(0);
        item["status"] = status;
        item["dir"] = r.complete->string();
        item["session"] = m.session.is_object() ? m.session.value("path", "") : "";
        item["frames"] = frames;
        item["seconds"] = m.seconds;
        item["until"] = m.until;
        line = fmt::format("  {:<24} {}  {} frames  {:.2f}s  {}", r.name, status, frames, m.seconds,
                           item["session"].get<std::string>());
        if (m.metrics.contains("ate_m"))
          line += fmt::format("  ATE {:.4f} m", m.metrics["ate_m"]["rmse"].get<double>());
        uint64_t run_bytes = 0;
        for (const StageRecord& s : m.stages)
          for (const std::string& key : s.keys) {
            const auto it = entry_bytes.find(s.name + "/" + key);
            if (it != entry_bytes.end()) run_bytes += it->second;
          }
        item["cache_bytes"] = run_bytes;
        if (frames > 0) {
          item["cache_mb_per_frame"] = run_bytes / 1e6 / static_cast<double>(frames);
          line += fmt::format("  cache {:.2f} MB per frame", item["cache_mb_per_frame"].get<double>());
        }
        item["stages"] = nlohmann::json::array();
        for (const StageRecord& s : m.stages) {
          item["stages"].push_back(
              {{"name", s.name}, {"items", s.items}, {"hits", s.hits}, {"computed", s.computed}, {"digest", s.digest}});
          if (!run->empty())
            line += fmt::format("\n    {:<14} {:>6} items {:>6} hits {:>6} computed  key digest {}", s.name, s.items,
                                s.hits, s.computed, s.digest);
        }
      } else {
        item["status"] = "failed";
        line = fmt::format("  {:<24} failed (no complete run)", r.name);
      }
      if (r.failure) {
        // The failed attempt: what failed, where, and where its record and partial outputs are (an
        // unreadable record shows as an attempt without details).
        const std::optional<RunManifest> f = TryReadManifest(*r.failure);
        const RunError error = f && f->error ? *f->error : RunError{};
        item["last_failure"] = {{"manifest", r.failure->string()},
                                {"started", f ? f->started : ""},
                                {"stage", error.stage},
                                {"exit_code", error.exit_code},
                                {"message", error.message}};
        line += fmt::format("\n    {} attempt failed{} (exit {}): {}  [{}]", r.complete ? "a later" : "the",
                            error.stage.empty() ? "" : " in " + error.stage, error.exit_code,
                            f && f->error ? error.message : "?", r.failure->string());
      }
      out["runs"].push_back(item);
      text += line + "\n";
    }
    if (!run->empty() && out["runs"].empty()) throw InputError(fmt::format("{}: no run named '{}'", root.string(), *run));
    std::fputs(*json ? (out.dump(1) + "\n").c_str() : text.c_str(), stdout);
    return 0;
  };
}

}  // namespace recon
