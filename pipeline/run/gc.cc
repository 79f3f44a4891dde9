#include "pipeline/run/gc.h"

#include <sys/stat.h>

#include <fmt/format.h>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <optional>
#include <set>
#include <tuple>

#include "pipeline/cache/cache.h"
#include "pipeline/cache/lease.h"
#include "pipeline/core/error.h"
#include "pipeline/core/fs.h"
#include "pipeline/core/log.h"
#include "pipeline/manifest/run_layout.h"
#include "pipeline/manifest/run_manifest.h"

namespace recon {
namespace {

namespace fs = std::filesystem;

constexpr double kSecondsPerDay = 86400.0;

double NowSeconds() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

// Seconds since the epoch of a path's last modification; 0 when it cannot be read.
double ModifiedSeconds(const fs::path& p) {
  struct stat st;
  if (::stat(p.c_str(), &st) != 0) return 0;
  return static_cast<double>(st.st_mtim.tv_sec) + 1e-9 * static_cast<double>(st.st_mtim.tv_nsec);
}

bool EndsWith(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

std::string StripSuffix(const std::string& s, const std::string& suffix) {
  return EndsWith(s, suffix) ? s.substr(0, s.size() - suffix.size()) : s;
}

}  // namespace

std::vector<CacheEntryInfo> ListCacheEntries(const fs::path& cache_root) {
  std::vector<CacheEntryInfo> out;
  const double now = NowSeconds();
  std::error_code ec;
  for (const auto& stage : fs::directory_iterator(cache_root, ec)) {
    const std::string stage_name = stage.path().filename().string();
    if (stage_name.empty() || stage_name.front() == '.' || !stage.is_directory(ec)) continue;
    for (const auto& prefix : fs::directory_iterator(stage.path(), ec)) {
      const std::string p = prefix.path().filename().string();
      if (p.size() != 2 || !prefix.is_directory(ec)) continue;  // .tmp, .trash
      for (const auto& entry : fs::directory_iterator(prefix.path(), ec)) {
        if (!fs::is_regular_file(entry.path() / "manifest.json", ec)) continue;
        CacheEntryInfo info;
        info.stage = stage_name;
        info.key = entry.path().filename().string();
        for (const auto& f : fs::directory_iterator(entry.path(), ec))
          if (f.is_regular_file(ec)) info.bytes += f.file_size(ec);
        info.age_days = std::max(0.0, now - ModifiedSeconds(entry.path())) / kSecondsPerDay;
        out.push_back(std::move(info));
      }
    }
  }
  std::sort(out.begin(), out.end(), [](const CacheEntryInfo& a, const CacheEntryInfo& b) {
    return std::tie(a.stage, a.key) < std::tie(b.stage, b.key);
  });
  return out;
}

std::vector<RunReferences> ListRunReferences(const fs::path& runs_dir) {
  std::vector<RunReferences> out;
  const double now = NowSeconds();
  std::error_code ec;
  std::vector<fs::path> dirs;
  for (const auto& e : fs::directory_iterator(runs_dir, ec)) {
    const std::string n = e.path().filename().string();
    // Hidden files are the publish locks; names with '~' are staging folders of runs in progress
    // (their process's lease protects what they use) or of killed ones.
    if (n.empty() || n.front() == '.' || n.find('~') != std::string::npos || !e.is_directory(ec)) continue;
    dirs.push_back(e.path());
  }
  std::sort(dirs.begin(), dirs.end());
  for (const fs::path& dir : dirs) {
    fs::path manifest = dir / kRunManifestName;
    if (!fs::is_regular_file(manifest, ec)) manifest = dir / kFailedManifestName;
    if (!fs::is_regular_file(manifest, ec)) continue;  // not a run folder
    RunReferences r;
    const std::string folder = dir.filename().string();
    r.name = StripSuffix(StripSuffix(folder, kFailedRunSuffix), kPreviousRunSuffix);
    r.manifest = manifest;
    r.age_days = std::max(0.0, now - ModifiedSeconds(manifest)) / kSecondsPerDay;
    ManifestFile file;
    try {
      file = ReadManifestFile(manifest);
    } catch (const Error& e) {
      throw InputError(
          fmt::format("{}; recon gc removes nothing while a run's references are unknown (repair or "
                      "remove that run folder)",
                      e.what()));
    }
    for (const StageRecord& s : file.manifest.stages)
      for (const std::string& key : s.keys) r.entries.push_back(s.name + "/" + key);
    out.push_back(std::move(r));
  }
  return out;
}

GcReport CollectGarbage(const fs::path& work_dir, const GcOptions& options, Logger* log) {
  std::error_code ec;
  if (!fs::is_directory(work_dir, ec)) throw InputError(work_dir.string() + ": work directory does not exist");
  const fs::path cache_root = work_dir / "cache";
  GcReport report;
  report.dry_run = options.dry_run;

  // Which runs protect their entries.
  const std::vector<RunReferences> runs = ListRunReferences(work_dir / "runs");
  std::set<std::string> names;
  for (const RunReferences& r : runs) names.insert(r.name);
  const std::set<std::string> named(options.keep_runs.begin(), options.keep_runs.end());
  for (const std::string& n : named)
    if (!names.count(n)) {
      std::string known;
      for (const std::string& k : names) known += (known.empty() ? "" : ", ") + k;
      throw UsageError(fmt::format("--keep-runs {}: no run of that name in {} (runs there: {})", n,
                                   (work_dir / "runs").string(), known.empty() ? "none" : known));
    }
  std::set<std::string> referenced, kept, dropped;
  for (const RunReferences& r : runs) {
    bool keep;
    if (named.count(r.name))
      keep = true;
    else if (options.older_than_days)
      keep = r.age_days <= *options.older_than_days;
    else
      keep = !options.keep_runs_given;
    (keep ? kept : dropped).insert(r.name);
    if (keep) referenced.insert(r.entries.begin(), r.entries.end());
  }
  for (const std::string& n : dropped)
    if (!kept.count(n)) report.dropped_runs.push_back(n);
  report.kept_runs.assign(kept.begin(), kept.end());
  if (!fs::is_directory(cache_root, ec)) return report;

  const Cache cache(cache_root, log);  // never pins: gc only lists and moves entries
  report.temporaries_removed = cache.SweepStaleTemporaries();

  std::optional<ExclusiveLeaseLock> lock(std::in_place, cache_root);
  const LeaseScan leases = lock->Scan();
  report.live_leases = leases.live + leases.unknown;
  report.dead_leases_removed = leases.dead_removed;

  std::vector<CacheEntryInfo> entries = ListCacheEntries(cache_root);
  std::vector<const CacheEntryInfo*> candidates;
  for (const CacheEntryInfo& e : entries) {
    const std::string id = e.stage + "/" + e.key;
    GcStageReport& s = report.stages[e.stage];
    ++s.entries;
    s.bytes += e.bytes;
    report.bytes_before += e.bytes;
    const bool is_referenced = referenced.count(id) > 0, is_pinned = leases.pinned.count(id) > 0;
    report.referenced += is_referenced;
    report.pinned += is_pinned;
    if (is_referenced || is_pinned) continue;
    if (options.older_than_days && e.age_days <= *options.older_than_days) continue;
    candidates.push_back(&e);
  }
  // Least recently used first; ties in a fixed order.
  std::stable_sort(candidates.begin(), candidates.end(),
                   [](const CacheEntryInfo* a, const CacheEntryInfo* b) { return a->age_days > b->age_days; });
  uint64_t size = report.bytes_before;
  std::vector<fs::path> trashed;
  for (const CacheEntryInfo* e : candidates) {
    if (options.max_size_bytes && size <= *options.max_size_bytes) break;
    if (!options.dry_run) {
      // Out of the key's place first, under the lock: a reader then finds the entry whole or not
      // at all. Deleting the files waits until the lock is released.
      const fs::path dir = cache_root / e->stage / e->key.substr(0, 2) / e->key;
      const fs::path trash = cache_root / e->stage / ".trash";
      CreateDirectories(trash);
      const fs::path dest = trash / UniqueTempName(e->key);
      if (std::rename(dir.c_str(), dest.c_str()) != 0) continue;  // gone already
      trashed.push_back(dest);
    }
    GcStageReport& s = report.stages[e->stage];
    ++s.removed;
    s.removed_bytes += e->bytes;
    size -= e->bytes;
  }
  report.bytes_after = size;
  report.above_max_size = options.max_size_bytes && size > *options.max_size_bytes;
  lock.reset();
  for (const fs::path& t : trashed) fs::remove_all(t, ec);
  return report;
}

uint64_t ParseByteSize(const std::string& text, const std::string& option) {
  auto bad = [&]() {
    return UsageError(fmt::format("{} {}: expected a size such as 500M, 20G or 1.5T (binary units)", option, text));
  };
  size_t pos = 0;
  double value = 0;
  try {
    value = std::stod(text, &pos);
  } catch (const std::exception&) {
    throw bad();
  }
  std::string unit = text.substr(pos);
  for (char& c : unit) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  unit = StripSuffix(StripSuffix(unit, "IB"), "B");
  double scale = 1;
  if (unit == "K")
    scale = 1024.0;
  else if (unit == "M")
    scale = 1024.0 * 1024;
  else if (unit == "G")
    scale = 1024.0 * 1024 * 1024;
  else if (unit == "T")
    scale = 1024.0 * 1024 * 1024 * 1024;
  else if (!unit.empty())
    throw bad();
  if (!std::isfinite(value) || value < 0 || value * scale > 1.8e19) throw bad();
  return static_cast<uint64_t>(value * scale);
}

}  // namespace recon
