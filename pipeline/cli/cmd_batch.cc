// `recon batch ROOT`: every session under ROOT, each as a `recon run` child process of this binary,
// N at a time with one shared cache (pipeline/run/batch.h).
#include <CLI/CLI.hpp>
#include <cstdio>
#include <filesystem>

#include "pipeline/cli/commands.h"
#include "pipeline/core/log.h"
#include "pipeline/run/batch.h"

namespace recon {

Action AddBatchCommand(CLI::App* app, Logger* log) {
  struct Args {
    BatchOptions options;
    std::string root, work = "recon_work", config;
    bool quiet = false, verbose = false;
  };
  auto a = std::make_shared<Args>();
  app->add_option("root", a->root, "folder whose sessions (one or two levels deep) are run")->required();
  app->add_option("--jobs,-j", a->options.jobs, "sessions run at the same time")->capture_default_str();
  app->add_option("--work", a->work, "shared work directory (cache/, runs/, batch/), as for recon run")
      ->capture_default_str();
  app->add_option("--config", a->config, "YAML config file passed to every run");
  app->add_option("--set", a->options.sets, "override one option for every run: stage.key=value (repeatable)");
  app->add_option("--threads", a->options.threads, "threads in all, split between the jobs (0 = SLURM_CPUS_PER_TASK if set, else one per core)")
      ->capture_default_str();
  app->add_flag("-q,--quiet", a->quiet, "only warnings (failed sessions) and errors");
  app->add_flag("-v,--verbose", a->verbose, "debug output");
  app->footer(
      "A folder is a session when it holds rgb.txt or depth.txt, or depth/ beside color/ (colour/, image/); a "
      "first-level folder that is not one may group sessions one level below. Every other folder is reported as "
      "skipped, with what was expected and what was found, at the start and in the summary (status 'skipped', no "
      "effect on the exit code); hidden folders and the work directory are left out silently. Each run goes to "
      "WORK/runs/<path under ROOT as written (symlinks not resolved), '/' as '__'>, its output to "
      "WORK/batch/logs/<run>.log; the summary to WORK/batch/summary.csv, summary.json and index.html.\n"
      "Exit codes: 0 every session succeeded; otherwise the exit code of the first failed session in the summary's "
      "order (2 config, 3 bad input, 4 I/O, 1 internal error or crash); 2 bad flags or config (before any session "
      "runs); 3 ROOT missing or holding no session.");
  return [a, log]() {
    log->SetLevel(a->quiet ? LogLevel::kWarn : a->verbose ? LogLevel::kDebug : LogLevel::kInfo);
    BatchOptions options = a->options;
    options.root = a->root;
    options.work = a->work;
    options.config = a->config;
    // The children are this very binary, so that batch and runs always agree on the version.
    std::error_code ec;
    options.executable = std::filesystem::read_symlink("/proc/self/exe", ec);
    if (ec) options.executable = "/proc/self/exe";
    const BatchSummary summary = RunBatch(options, log);
    std::printf("%s\n", (summary.work / "batch" / "summary.json").string().c_str());
    return summary.exit_code;
  };
}

}  // namespace recon
