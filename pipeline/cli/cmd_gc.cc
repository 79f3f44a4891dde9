#include <CLI/CLI.hpp>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <cstdio>

#include "pipeline/cli/commands.h"
#include "pipeline/core/error.h"
#include "pipeline/core/log.h"
#include "pipeline/run/gc.h"

namespace recon {
namespace {

std::string Size(uint64_t b) {
  if (b < 1024 * 1024) return fmt::format("{:.1f} KiB", b / 1024.0);
  if (b < 1024ull * 1024 * 1024) return fmt::format("{:.1f} MiB", b / (1024.0 * 1024));
  return fmt::format("{:.2f} GiB", b / (1024.0 * 1024 * 1024));
}

std::string Join(const std::vector<std::string>& v) {
  std::string out;
  for (const std::string& s : v) out += (out.empty() ? "" : ", ") + s;
  return out.empty() ? "none" : out;
}

}  // namespace

Action AddGcCommand(CLI::App* app, Logger* log) {
  auto work = std::make_shared<std::string>();
  auto opts = std::make_shared<GcOptions>();
  auto older = std::make_shared<double>(0);
  auto max_size = std::make_shared<std::string>();
  auto json = std::make_shared<bool>(false);
  app->add_option("work", *work, "work directory (as given to recon run --work)")->required();
  CLI::Option* keep = app->add_option("--keep-runs", opts->keep_runs,
                                      "only these runs (names under WORK/runs) keep their entries; default: every run");
  CLI::Option* older_opt = app->add_option(
      "--older-than", *older,
      "runs written more than DAYS days ago no longer keep their entries (unless named in --keep-runs), and only "
      "entries unused for DAYS days are removed");
  older_opt->type_name("DAYS")->check(CLI::NonNegativeNumber);
  CLI::Option* max_opt = app->add_option(
      "--max-size", *max_size,
      "remove the removable entries least recently used first, only until the cache is at most SIZE (500M, 20G)");
  max_opt->type_name("SIZE");
  app->add_flag("--dry-run", opts->dry_run, "say what would be removed; remove nothing");
  app->add_flag("--json", *json, "print the report as JSON");
  app->footer(
      "Entries a running recon process uses are never removed, whatever the options; removing a run folder under "
      "WORK/runs first makes its entries removable. Exit codes: 0 done, 2 bad option or unknown --keep-runs name, "
      "3 missing work directory or unreadable run manifest (nothing removed), 4 I/O error.");
  return [=]() {
    GcOptions o = *opts;
    o.keep_runs_given = keep->count() > 0;
    if (older_opt->count() > 0) o.older_than_days = *older;
    if (max_opt->count() > 0) o.max_size_bytes = ParseByteSize(*max_size, "--max-size");
    const GcReport r = CollectGarbage(*work, o, log);
    size_t entries = 0, removed = 0;
    uint64_t removed_bytes = 0;
    nlohmann::json out = {{"work", *work},
                          {"dry_run", r.dry_run},
                          {"kept_runs", r.kept_runs},
                          {"dropped_runs", r.dropped_runs},
                          {"referenced_entries", r.referenced},
                          {"pinned_entries", r.pinned},
                          {"live_leases", r.live_leases},
                          {"dead_leases_removed", r.dead_leases_removed},
                          {"temporaries_removed", r.temporaries_removed},
                          {"bytes_before", r.bytes_before},
                          {"bytes_after", r.bytes_after},
                          {"above_max_size", r.above_max_size},
                          {"stages", nlohmann::json::object()}};
    std::string text =
        fmt::format("recon gc {}{}\nkept runs: {}\nnot kept: {}\n", *work,
                    r.dry_run ? " (dry run: nothing removed)" : "", Join(r.kept_runs), Join(r.dropped_runs));
    text += fmt::format("  {:<14} {:>8} {:>11} {:>9} {:>11}\n", "stage", "entries", "size",
                        r.dry_run ? "would go" : "removed", "freed");
    for (const auto& [stage, s] : r.stages) {
      out["stages"][stage] = {
          {"entries", s.entries}, {"bytes", s.bytes}, {"removed", s.removed}, {"removed_bytes", s.removed_bytes}};
      text += fmt::format("  {:<14} {:>8} {:>11} {:>9} {:>11}\n", stage, s.entries, Size(s.bytes), s.removed,
                          Size(s.removed_bytes));
      entries += s.entries;
      removed += s.removed;
      removed_bytes += s.removed_bytes;
    }
    text += fmt::format("  {:<14} {:>8} {:>11} {:>9} {:>11}\n", "total", entries, Size(r.bytes_before), removed,
                        Size(removed_bytes));
    text += fmt::format("{} entries referenced by kept runs, {} in use by {} running process(es)", r.referenced,
                        r.pinned, r.live_leases);
    if (r.dead_leases_removed > 0 || r.temporaries_removed > 0)
      text += fmt::format("; cleared {} lease(s) and {} temporary folder(s) of ended processes", r.dead_leases_removed,
                          r.temporaries_removed);
    text +=
        fmt::format("\ncache {} -> {}{}\n", Size(r.bytes_before), Size(r.bytes_after), r.dry_run ? " (if run)" : "");
    std::fputs(*json ? (out.dump(1) + "\n").c_str() : text.c_str(), stdout);
    if (r.above_max_size)
      log->Warn(
          "the cache is still {} after gc, above --max-size: the kept runs and running processes use that "
          "much; keep fewer runs (--keep-runs, --older-than) to go below",
          Size(r.bytes_after));
    return 0;
  };
}

}  // namespace recon
