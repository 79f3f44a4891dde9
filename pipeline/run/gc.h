// `recon gc`: removes the cache entries no kept run references, while other runs use the cache.
//
// The references are the item keys every run manifest in WORK/runs lists per stage (run.json of a
// complete run, run.failed.json of a failed attempt, whose finished items a re-run reuses, and
// NAME.prev of a publish under way). Entries pinned by a live process's lease (pipeline/cache/
// lease.h) are never removed, whatever the options: the collector decides under the leases'
// exclusive lock, and moves its victims into each stage's .trash before deleting them, so a reader
// sees an entry whole or not at all.
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <vector>

namespace recon {

class Logger;

struct GcOptions {
  // The runs whose entries stay. Without keep_runs and older_than_days: every run.
  std::vector<std::string> keep_runs;
  bool keep_runs_given = false;
  // Runs whose manifest was written more than this many days ago stop protecting their entries
  // (runs named in keep_runs always protect theirs), and only entries unused for this long go.
  std::optional<double> older_than_days;
  // Remove the candidates least recently used first, only until the cache is no larger than this.
  std::optional<uint64_t> max_size_bytes;
  bool dry_run = false;
};

// One cache entry as found on disk.
struct CacheEntryInfo {
  std::string stage, key;
  uint64_t bytes = 0;
  double age_days = 0;  // since it was last used (written or hit)
};

// Every complete entry under a cache root (manifest present; .tmp, .trash and .leases left out).
std::vector<CacheEntryInfo> ListCacheEntries(const std::filesystem::path& cache_root);

// A run folder as gc reads it.
struct RunReferences {
  std::string name;                  // runs/NAME, NAME.failed and NAME.prev all count as NAME
  std::filesystem::path manifest;    // run.json or run.failed.json
  double age_days = 0;               // since the manifest was written
  std::vector<std::string> entries;  // "stage/key"
};

// Every run folder under WORK/runs. Throws InputError naming the file when a manifest cannot be
// read: gc removes nothing while a run's references are unknown.
std::vector<RunReferences> ListRunReferences(const std::filesystem::path& runs_dir);

struct GcStageReport {
  size_t entries = 0, removed = 0;
  uint64_t bytes = 0, removed_bytes = 0;
};

struct GcReport {
  std::map<std::string, GcStageReport> stages;
  std::vector<std::string> kept_runs, dropped_runs;
  size_t referenced = 0;  // entries a kept run references
  size_t pinned = 0;      // entries live processes use
  int live_leases = 0, dead_leases_removed = 0, temporaries_removed = 0;
  uint64_t bytes_before = 0, bytes_after = 0;
  bool dry_run = false;
  bool above_max_size = false;  // the kept and pinned entries alone exceed max_size_bytes
};

// Throws UsageError for a --keep-runs name that no run has (a typo must not empty the cache),
// InputError for a missing work directory or an unreadable manifest, IoError when the lock cannot
// be taken.
GcReport CollectGarbage(const std::filesystem::path& work_dir, const GcOptions& options, Logger* log);

// "500M", "2G", "1.5T", "123456" (bytes), binary multiples (K = 1024), an optional "B"/"iB" suffix.
// Throws UsageError naming the option.
uint64_t ParseByteSize(const std::string& text, const std::string& option);

}  // namespace recon
