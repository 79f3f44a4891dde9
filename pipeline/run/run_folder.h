// A run's folders under WORK/runs, published atomically so that a folder always describes exactly
// one run:
//   NAME/                           the last complete run (run.json, config.yaml, trajectory, maps)
//   NAME.failed/                    the last attempt, when it failed after NAME was published:
//                                   run.failed.json (the error and the stage) and what it produced
//   NAME.prev/                      the run NAME replaced, only while the two renames of a publish
//                                   are under way (a publish interrupted there is recovered)
//   .NAME~host~pid~n~rand.tmp/      a run in progress (its staging folder; a dead writer's is swept)
//   .NAME.lock                      held while one of these folders is renamed
// A run writes everything into its staging folder. On success the previous NAME becomes NAME.prev,
// the staging folder becomes NAME, then NAME.prev and NAME.failed are removed; on failure the staging
// folder becomes NAME.failed and NAME is not touched.
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "pipeline/manifest/run_layout.h"  // the suffixes and file names, FailedRunDir, IsFailedRunDir

namespace recon {

// Throws UsageError unless `name` can name a run folder: a plain folder name, not hidden, not
// ending in ".failed" or ".prev".
void CheckRunName(const std::string& name);

// One run name's folders under WORK/runs.
struct RunListing {
  std::string name;
  std::optional<std::filesystem::path> complete;  // runs/NAME, holding run.json
  std::optional<std::filesystem::path> failure;   // LatestFailure, or a failed attempt with no complete run
};

// Every run under `runs_dir`, sorted by name (staging folders and locks are not runs).
std::vector<RunListing> ListRuns(const std::filesystem::path& runs_dir);

// One run being written: its staging folder and how it is published.
class RunFolder {
 public:
  // Recovers an interrupted publish of NAME, sweeps dead writers' staging folders under `runs_dir`
  // and creates this run's staging folder. Throws IoError.
  RunFolder(std::filesystem::path runs_dir, std::string name);
  // Removes the staging folder if neither publish took it (nothing under NAME changes).
  ~RunFolder();
  RunFolder(const RunFolder&) = delete;
  RunFolder& operator=(const RunFolder&) = delete;

  // Where the run writes its outputs.
  const std::filesystem::path& staging() const { return staging_; }
  // runs/NAME, where a successful run ends up.
  const std::filesystem::path& final_dir() const { return final_; }

  // The staging folder becomes runs/NAME (the previous run removed, and runs/NAME.failed with it).
  // Throws IoError; the previous run is then still in place (or in NAME.prev, recovered next time).
  void Publish();
  // The staging folder becomes runs/NAME.failed (replacing an older failed attempt); runs/NAME is
  // left as it is. Throws IoError.
  void PublishFailure();

 private:
  std::filesystem::path runs_dir_;
  std::string name_;
  std::filesystem::path final_;
  std::filesystem::path staging_;
};

}  // namespace recon
