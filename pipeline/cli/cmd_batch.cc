// `recon batch ROOT`: every session under ROOT, each as a `recon run` child process of this binary,
// N at a time with one shared cache (pipeline/run/batch.h).
#include <CLI/CLI.hpp>
#include <cstdio>
#include <filesystem>

#include "pipeline/cli/commands.h"
#include "pipeline/core/error.h"
#include "pipeline/core/log.h"
#include "pipeline/run/batch.h"
#include "pipeline/run/slurm_batch.h"

namespace recon {

Action AddBatchCommand(CLI::App* app, Logger* log) {
  struct Args {
    BatchOptions options;
    SlurmOptions slurm;
    KubernetesOptions k8s;
    std::string root, work = "recon_work", config, engine = "local", slurm_task, slurm_summary, slurm_shard;
    bool quiet = false, verbose = false;
  };
  auto a = std::make_shared<Args>();
  app->add_option("root", a->root, "folder whose sessions (one or two levels deep) are run");
  app->add_option("--jobs,-j", a->options.jobs, "sessions run at the same time")->capture_default_str();
  app->add_option("--work", a->work, "shared work directory (cache/, runs/, batch/), as for recon run")
      ->capture_default_str();
  app->add_option("--config", a->config, "YAML config file passed to every run");
  app->add_option("--set", a->options.sets, "override one option for every run: stage.key=value (repeatable)");
  app->add_option("--threads", a->options.threads,
                  "threads in all, split between the jobs (0 = SLURM_CPUS_PER_TASK if set, else one per core)")
      ->capture_default_str();
  app->add_option("--engine", a->engine, "local: runs here, --jobs at a time; slurm: a Slurm job array")
      ->check(CLI::IsMember({"local", "slurm", "kubernetes"}))
      ->capture_default_str();
  const std::string slurm = "Slurm (--engine slurm)";
  app->add_option("--partition", a->slurm.partition, "partition of the jobs (default: the cluster's)")->group(slurm);
  app->add_option("--time", a->slurm.time, "time limit per session task, e.g. 2:00:00")->group(slurm);
  app->add_option("--cpus-per-task", a->slurm.cpus_per_task, "CPUs per session task (its run's threads)")
      ->capture_default_str()
      ->group(slurm);
  app->add_option("--mem", a->slurm.mem, "memory per session task, e.g. 4G")->group(slurm);
  app->add_option("--max-running", a->slurm.max_running, "at most K session tasks at once (0: no limit)")
      ->capture_default_str()
      ->group(slurm);
  app->add_option("--sbatch-arg", a->slurm.sbatch_args, "one more sbatch argument for both jobs (repeatable)")
      ->allow_extra_args(false)
      ->group(slurm);
  app->add_flag("--dry-run", a->slurm.dry_run, "print the job scripts and sbatch commands; submit nothing")
      ->group(slurm);
  app->add_flag("--wait", a->slurm.wait, "wait for the summary job; exit with the batch's exit code")->group(slurm);
  app->add_option("--shard-frames", a->slurm.shard_frames,
                  "sessions longer than N frames: their per-frame stages first, in shard tasks of N frames "
                  "(0: off)")
      ->check(CLI::NonNegativeNumber)
      ->group(slurm);
  // What the jobs run (hidden): one array task, and the summary.
  const std::string k8s = "Kubernetes (--engine kubernetes; also --cpus-per-task, --mem, --max-running, --shard-frames)";
  app->add_option("--image", a->k8s.image, "container image with recon (required)")->group(k8s);
  app->add_option("--volume-claim", a->k8s.volume_claim, "PersistentVolumeClaim holding ROOT and WORK (required)")
      ->group(k8s);
  app->add_option("--mount-path", a->k8s.mount_path,
                  "where the pods mount it: the path under which this machine sees ROOT and WORK (default: their "
                  "common parent)")
      ->group(k8s);
  app->add_option("--recon-path", a->k8s.recon_path, "recon inside the image")->capture_default_str()->group(k8s);
  app->add_option("--job-name", a->k8s.job_name, "prefix of the Jobs' names (default: recon-<hash of WORK>)")
      ->group(k8s);
  // What the tasks run (the index from SLURM_ARRAY_TASK_ID or JOB_COMPLETION_INDEX).
  app->add_option("--task,--slurm-task", a->slurm_task)->group("");
  app->add_option("--summary-task,--slurm-summary", a->slurm_summary)->group("");
  app->add_option("--shard-task,--slurm-shard", a->slurm_shard)->group("");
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
      "runs); 3 ROOT missing or holding no session.\n"
      "--engine slurm submits one array task per session (sbatch --array=0-(N-1)%K) and a summary job after them "
      "(afterany) that writes the same summary; WORK must be on a filesystem every node sees. With --shard-frames N, "
      "sessions longer than N frames are first split into shard tasks of N frames (their per-frame stages, and "
      "registration pairs when registration.prediction=none), an array job the session tasks wait for. It prints the job ids; "
      "with --wait it exits with the batch's exit code, else 0 once submitted (4 when sbatch is missing or refuses). "
      "Resubmitting the same command resumes from the cache.\n"
      "--engine kubernetes writes the same plan as Kubernetes Indexed Jobs (JOB_COMPLETION_INDEX picks the session; "
      "a pod failure policy does not retry exit codes 2 and 3) to WORK/batch/kubernetes/, with a submit.sh that "
      "applies them in order with kubectl; ROOT and WORK must be on the --volume-claim (docs/cluster.md).");
  return [a, log]() {
    log->SetLevel(a->quiet ? LogLevel::kWarn : a->verbose ? LogLevel::kDebug : LogLevel::kInfo);
    if (!a->slurm_task.empty()) return RunSlurmTask(a->slurm_task, log);
    if (!a->slurm_summary.empty()) return RunSlurmSummary(a->slurm_summary, log);
    if (!a->slurm_shard.empty()) return RunSlurmShard(a->slurm_shard, log);
    if (a->root.empty()) throw UsageError("batch: ROOT is required (the folder whose sessions are run)");
    BatchOptions options = a->options;
    options.root = a->root;
    options.work = a->work;
    options.config = a->config;
    // The children are this very binary, so that batch and runs always agree on the version.
    std::error_code ec;
    options.executable = std::filesystem::read_symlink("/proc/self/exe", ec);
    if (ec) options.executable = "/proc/self/exe";
    if (a->engine == "slurm") {
      const SlurmSubmission sub = SubmitSlurmBatch(options, a->slurm, log);
      if (a->slurm.dry_run) {
        const std::filesystem::path dir = std::filesystem::absolute(options.work) / "batch" / "slurm";
        if (sub.shards > 0) std::printf("# %s\n%s\n", (dir / "shards.sbatch").c_str(), sub.shard_script.c_str());
        std::printf("# %s\n%s\n# %s\n%s\n", (dir / "array.sbatch").c_str(), sub.array_script.c_str(),
                    (dir / "summary.sbatch").c_str(), sub.summary_script.c_str());
        auto line = [](const std::vector<std::string>& args) {
          std::string out;
          for (const std::string& s : args) out += (out.empty() ? "" : " ") + s;
          return out;
        };
        if (sub.shards > 0) std::printf("%s\n", line(sub.shard_command).c_str());
        std::printf("%s\n%s\n", line(sub.array_command).c_str(), line(sub.summary_command).c_str());
        return 0;
      }
      if (!sub.shard_job.empty()) std::printf("%s ", sub.shard_job.c_str());
      std::printf("%s %s\n", sub.array_job.c_str(), sub.summary_job.c_str());
      return a->slurm.wait ? sub.exit_code : 0;
    }
    if (a->engine == "kubernetes") {
      const KubernetesBatch k = WriteKubernetesBatch(options, a->slurm, a->k8s, log);
      if (a->slurm.dry_run) {
        if (k.shards > 0) std::printf("# %s\n%s\n", (k.dir / "shards.yaml").c_str(), k.shards_yaml.c_str());
        std::printf("# %s\n%s\n# %s\n%s\n# %s\n%s", (k.dir / "sessions.yaml").c_str(), k.sessions_yaml.c_str(),
                    (k.dir / "summary.yaml").c_str(), k.summary_yaml.c_str(), (k.dir / "submit.sh").c_str(),
                    k.submit_sh.c_str());
        return 0;
      }
      std::printf("%s\n", (k.dir / "submit.sh").c_str());
      return 0;
    }
    if (a->slurm.shard_frames > 0)
      throw UsageError("batch: --shard-frames shards sessions across Slurm tasks (--engine slurm); on one machine a "
                       "run already uses every thread it is given");
    const BatchSummary summary = RunBatch(options, log);
    std::printf("%s\n", (summary.work / "batch" / "summary.json").string().c_str());
    return summary.exit_code;
  };
}

}  // namespace recon
