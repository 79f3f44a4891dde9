// `recon batch ROOT`: every session folder under ROOT run with one shared cache, N at a time. Each
// session runs as a child process (`recon run`), so that a crash in one cannot take the batch
// down; the batch goes on past a failing session and writes a summary of all of them:
//   WORK/batch/summary.csv, summary.json   session, frames, status + error line, exit code, ATE, seconds;
//                                          and the folders under ROOT not run, with the reason
//   WORK/batch/index.html                  links to each run's report.html (if present) and run.json
//   WORK/batch/logs/<run>.log              each child's output
// The summary is rewritten (atomically) after every session, so a batch stopped midway leaves one.
#pragma once

#include <filesystem>
#include <functional>
#include <nlohmann/json.hpp>
#include <optional>
#include <sys/types.h>
#include <string>
#include <vector>

#include "pipeline/core/log.h"

namespace recon {

// What `recon batch` was asked to do.
struct BatchOptions {
  std::filesystem::path root;                 // folder holding the sessions
  std::filesystem::path work = "recon_work";  // shared work directory (cache/, runs/, batch/)
  int jobs = 1;                               // sessions run at the same time
  int threads = 0;                            // threads in all, split between the jobs (0 = one per core)
  std::filesystem::path config;               // --config passed to every run (empty: none)
  std::vector<std::string> sets;              // --set passed to every run
  std::filesystem::path executable;           // the recon binary the children run

  // Throws UsageError for jobs < 1, threads < 0 or no executable.
  void Check() const;
};

// A session found under the root.
struct BatchSession {
  std::filesystem::path path;  // the session folder, under the root as written (symlinks not resolved)
  std::string relative;        // its path relative to the root ("fr1/desk"), from the folder names as written
  std::string run_name;        // WORK/runs/<run_name>: `relative` with '/' as "__" (then "~2", "~3" if taken)
};

// A folder under the root that is not run, so that the user learns why instead of a count that
// silently falls short of what they put there.
struct SkippedFolder {
  std::string relative;  // path relative to the root, as written
  std::string reason;    // what was expected and, where cheap to tell, what was found
};

// What FindSessions found.
struct FoundSessions {
  std::vector<BatchSession> sessions;  // sorted by relative path
  std::vector<SkippedFolder> skipped;  // sorted by relative path
};

// True when `dir` looks like a session: rgb.txt or depth.txt (TUM / ICL-NUIM layout), depth/
// beside color/, colour/ or image/ (Open3D / Redwood), or frame-NNNNNN.color.* files (7-Scenes). A folder with only part of a layout counts,
// so that `recon run` reports what is missing instead of the batch skipping it.
bool LooksLikeSession(const std::filesystem::path& dir);

// Sessions one or two levels below `root`, not descending into a session; hidden folders and
// `skip` (the work directory) are left out silently. Skipped: each first-level folder that is not
// a session and holds none one level down, and each non-session subfolder of a first-level folder
// that does (a grouping folder, itself not reported); unreadable folders with the OS error.
// Throws InputError when `root` is not a folder or cannot be read.
FoundSessions FindSessions(const std::filesystem::path& root, const std::filesystem::path& skip = {});

// The outcome of one session.
struct SessionResult {
  BatchSession session;
  std::string status = "pending";    // pending | running | ok | failed
  int exit_code = -1;                // the child's exit code (1 when it was killed by a signal)
  std::string error;                 // the child's error line, for failed sessions
  std::optional<int> frames;         // frames used (run.json)
  std::optional<double> ate_rmse_m;  // ATE RMSE when the session has ground truth
  double seconds = 0;                // wall time of the child
  std::filesystem::path log_file;
};

// The whole batch.
struct BatchSummary {
  std::filesystem::path root;
  std::filesystem::path work;
  int jobs = 1;
  int threads_per_job = 1;
  std::vector<SessionResult> results;  // in FindSessions order
  std::vector<SkippedFolder> skipped;  // folders under the root not run (no effect on exit_code)
  double seconds = 0;
  int exit_code = 0;  // BatchExitCode(results)
};

// 0 when every session succeeded, else the exit code of the first failed session (in summary
// order): 2 config, 3 bad input, 4 I/O, 1 internal error or crash.
int BatchExitCode(const std::vector<SessionResult>& results);

// Runs the batch (the config is validated first: a bad --config/--set fails before any session
// runs, with ConfigError). Progress goes to `log`, starting with a warning per skipped folder.
// Throws InputError when the root holds no session.
BatchSummary RunBatch(const BatchOptions& options, Logger* log);

// What both engines (this machine's RunBatch, Slurm's array tasks) share.
// The batch before any session runs: options and config checked (UsageError, ConfigError), sessions
// found (InputError when none), skipped folders warned about, WORK/batch/logs created and a first
// summary (every session pending) written unless `write` is false. At most `jobs_wanted` sessions at a
// time (fewer if there are fewer), each with threads_per_job(that number) threads.
BatchSummary PrepareBatch(const BatchOptions& options, int jobs_wanted,
                          const std::function<int(int jobs)>& threads_per_job, Logger* log, bool write = true);
// The `recon run` command line of one session (with --threads threads_per_job when pass_threads; a
// Slurm task leaves it out, so the run takes SLURM_CPUS_PER_TASK).
std::vector<std::string> SessionRunArgs(const BatchOptions& options, const BatchSummary& summary,
                                        const SessionResult& r, bool pass_threads);
// Starts args (args[0] a path) with stdout and stderr to log_file, stdin from /dev/null. Throws IoError.
pid_t SpawnSession(const std::vector<std::string>& args, const std::filesystem::path& log_file);
// SpawnSession, then waits for the child: its waitpid status.
int RunLogged(const std::vector<std::string>& args, const std::filesystem::path& log_file);
// Fills in `result` once its `recon run` child has ended with waitpid status `wait_status` after
// `seconds`: exit code (1 for a signal, named in the error), status, error line from its log, frames
// and ATE from its run.json; and writes the run's report.html (a warning on `log` if it cannot).
void CompleteSession(const std::filesystem::path& executable, const std::filesystem::path& work, int wait_status,
                     double seconds, SessionResult* result, Logger* log);

// The summary formats, and writing all three (plus nothing else) to WORK/batch/. Throws IoError.
std::string BatchSummaryCsv(const BatchSummary& summary);
nlohmann::json BatchSummaryJson(const BatchSummary& summary);
std::string BatchIndexHtml(const BatchSummary& summary);
void WriteBatchSummary(const BatchSummary& summary);

}  // namespace recon
