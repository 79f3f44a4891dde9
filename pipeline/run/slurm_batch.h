// `recon batch ROOT --engine slurm`: the batch as a Slurm job array, one array task per session, and a
// summary job that depends on the array (afterany) and writes WORK/batch/summary.csv, summary.json and
// index.html as the local batch does. The work directory (its cache) is the coordination point: it
// must be on a filesystem every node sees, and the cache is safe for several writers on several
// machines, so resubmitting the same command resumes where the last one stopped (finished sessions
// are cache hits).
//
// With --shard-frames, a first array job computes the per-frame work of the long sessions in shards
// (one task per shard), and the session array depends on it (afterany: a failed shard only leaves the
// session task more to compute, and that task reports any error).
//
// Files, all under WORK/batch/:
//   slurm/plan.json            what the tasks run: sessions, run names, config, the recon binary, shards
//   slurm/array.sbatch         the array job's script; slurm/summary.sbatch the summary job's;
//                              slurm/shards.sbatch the shard array's
//   logs/<run>.frames-A-B.log  (or .pairs-A-B) a shard's `recon run` output
//   slurm/results/<run>.json   one per finished task (its SessionResult); a task without one was
//                              cancelled, timed out or lost its node, and the summary says so
//   logs/<run>.log             the session's `recon run` output; logs/slurm-<job>_<task>.out Slurm's
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "pipeline/core/log.h"
#include "pipeline/run/batch.h"

namespace recon {

struct SlurmOptions {
  std::string partition;                 // --partition (empty: the cluster's default)
  std::string time;                      // --time per task, Slurm's format (empty: the partition's limit)
  std::string mem;                       // --mem per task, e.g. 4G (empty: the cluster's default)
  int cpus_per_task = 2;                 // --cpus-per-task; each run takes that many threads
  int max_running = 0;                   // at most this many tasks at once (--array=...%K); 0: no limit
  std::vector<std::string> sbatch_args;  // more sbatch arguments, for both jobs (e.g. --account=lab)
  bool dry_run = false;                  // print the scripts and the sbatch commands, submit nothing
  bool wait = false;                     // block until the summary job has ended; exit with its code
  // > 0: a session longer than this many frames first has its per-frame stages (and, when its pairs
  // do not depend on each other, its registration pairs) computed by shard tasks of that many frames,
  // an array job the session tasks depend on; each session task then runs from the shared cache.
  int shard_frames = 0;

  // Throws UsageError for cpus_per_task < 1 or max_running < 0.
  void Check() const;
};

// What a submission did (or, with dry_run, would do).
struct SlurmSubmission {
  std::string shard_job;                 // the shard array job ("" when no session is sharded)
  std::vector<std::string> shard_command;
  std::string shard_script;
  size_t shards = 0;
  std::string array_job;                 // job ids as sbatch printed them (empty with dry_run)
  std::string summary_job;
  std::vector<std::string> array_command;  // the sbatch command lines
  std::vector<std::string> summary_command;
  std::string array_script;              // the scripts' text
  std::string summary_script;
  size_t sessions = 0;
  int exit_code = 0;  // with wait: the batch's exit code (BatchExitCode), as the summary job wrote it
};

// Submits the batch (after the checks the local batch makes: a bad config fails here, before any
// job). Throws UsageError / ConfigError / InputError as PrepareBatch, IoError when sbatch is missing
// or refuses a job (its message included).
SlurmSubmission SubmitSlurmBatch(const BatchOptions& options, const SlurmOptions& slurm, Logger* log);

// An array task (`recon batch --slurm-task PLAN`, index from SLURM_ARRAY_TASK_ID): runs its session as a
// `recon run` child and writes slurm/results/<run>.json. Returns the session's exit code, so that the
// task's state in Slurm says whether the session failed.
int RunSlurmTask(const std::filesystem::path& plan, Logger* log);

// `recon batch ROOT --engine kubernetes`: the same plan, as Kubernetes Indexed Jobs (one index per
// session, JOB_COMPLETION_INDEX picks it; one per shard when sharding) and a summary Job, written to
// WORK/batch/kubernetes/ with a submit.sh that applies them in order with kubectl. recon does not call
// kubectl itself. The work directory and ROOT must be on one PersistentVolumeClaim (ReadWriteMany),
// mounted in the pods at the path where this machine sees it.
struct KubernetesOptions {
  std::string image;                         // container image holding recon (required)
  std::string volume_claim;                  // PersistentVolumeClaim holding ROOT and WORK (required)
  std::filesystem::path mount_path;          // where it is mounted (empty: ROOT's and WORK's common parent)
  std::filesystem::path recon_path = "/usr/local/bin/recon";  // recon inside the image
  std::string job_name;                      // prefix of the Jobs' names (empty: recon-<hash of WORK>)

  // Throws UsageError when image or volume_claim is missing or the job name is not a DNS label.
  void Check() const;
};

struct KubernetesBatch {
  std::filesystem::path dir;  // WORK/batch/kubernetes
  std::string sessions_yaml, shards_yaml, summary_yaml, submit_sh;  // shards_yaml empty: no shard
  size_t sessions = 0, shards = 0;
};

// Writes the plan and the manifests (with slurm.dry_run, returns them and writes nothing). Uses
// slurm's cpus_per_task, mem, max_running (the Jobs' parallelism) and shard_frames. Throws as
// SubmitSlurmBatch, and UsageError when ROOT or WORK is not under the mount path.
KubernetesBatch WriteKubernetesBatch(const BatchOptions& options, const SlurmOptions& slurm,
                                     const KubernetesOptions& k8s, Logger* log);

// A shard task (`recon batch --slurm-shard PLAN`, index from SLURM_ARRAY_TASK_ID): one shard of a long
// session (`recon run --frames A:B` or `--pairs A:B`) into the shared cache. Returns its exit code.
int RunSlurmShard(const std::filesystem::path& plan, Logger* log);

// The summary job (`recon batch --slurm-summary PLAN`): the summary from every task's result; a
// session without one is failed (exit code 1) with the reason. Returns the batch's exit code.
int RunSlurmSummary(const std::filesystem::path& plan, Logger* log);

}  // namespace recon
