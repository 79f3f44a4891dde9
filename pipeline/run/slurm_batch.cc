#include "pipeline/run/slurm_batch.h"

#include <fmt/format.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cctype>
#include <chrono>
#include <cstdlib>
#include <ctime>
#include <limits>
#include <nlohmann/json.hpp>
#include <thread>

#include "pipeline/core/error.h"
#include "pipeline/core/fs.h"
#include "pipeline/core/hash.h"
#include "pipeline/run/pipeline_config.h"
#include "pipeline/stage/context.h"
#include "stages/decode/session.h"
#include "stages/registration/registration_stage.h"

namespace recon {
namespace {

constexpr int kPlanVersion = 2;  // 2: shards

fs::path SlurmDir(const fs::path& work) { return work / "batch" / "slurm"; }
// Beside the plan (WORK/batch/slurm or WORK/batch/kubernetes).
fs::path ResultFile(const fs::path& plan_file, const std::string& run_name) {
  return plan_file.parent_path() / "results" / (run_name + ".json");
}

// A word for /bin/sh: single-quoted, with any ' written as '\''.
std::string ShellQuote(const std::string& s) {
  std::string out = "'";
  for (char c : s) out += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return out + "'";
}

std::string ShellLine(const std::vector<std::string>& args) {
  std::string out;
  for (const std::string& a : args) out += (out.empty() ? "" : " ") + ShellQuote(a);
  return out;
}

// `name` from PATH, or an IoError saying what to install.
fs::path FindProgram(const std::string& name) {
  const char* path = std::getenv("PATH");
  std::string dirs = path ? path : "/usr/local/bin:/usr/bin:/bin";
  size_t start = 0;
  while (start <= dirs.size()) {
    size_t end = dirs.find(':', start);
    if (end == std::string::npos) end = dirs.size();
    const fs::path candidate = fs::path(dirs.substr(start, end - start)) / name;
    if (::access(candidate.c_str(), X_OK) == 0) return candidate;
    start = end + 1;
  }
  throw IoError(fmt::format("{}: not found on PATH: --engine slurm needs Slurm's commands (Debian: slurm-client; "
                            "scripts/slurm-local starts a one-machine cluster)",
                            name));
}

// Runs a Slurm command, returning its output (stdout and stderr); throws IoError when it fails.
std::string RunSlurmCommand(const std::vector<std::string>& args, const fs::path& out_file) {
  std::vector<std::string> full = args;
  full[0] = FindProgram(args[0]).string();
  const int status = RunLogged(full, out_file);
  std::string out = TryReadFile(out_file).value_or("");
  while (!out.empty() && (out.back() == '\n' || out.back() == '\r')) out.pop_back();
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0)
    throw IoError(fmt::format("{} failed ({}): {}", args[0],
                              WIFEXITED(status) ? fmt::format("exit code {}", WEXITSTATUS(status)) : "killed",
                              out.empty() ? "no output" : out));
  return out;
}

// One shard task: session frames [first, end) of session `session` (its index in the summary).
struct Shard {
  size_t session = 0;
  size_t first = 0, end = 0;
  bool pairs = false;  // --pairs (registration too) instead of --frames
  std::string RunName(const std::string& session_run) const {
    return fmt::format("{}.{}-{}-{}", session_run, pairs ? "pairs" : "frames", first, end);
  }
};

// The shards of the sessions longer than `shard_frames` frames. A session that cannot be read is not
// sharded: its session task reports the error.
std::vector<Shard> PlanShards(const BatchOptions& options, const BatchSummary& summary, int shard_frames,
                              Logger* log) {
  std::vector<Shard> shards;
  if (shard_frames <= 0) return shards;
  PipelineConfig config;
  LoadConfig(&config, options.config, options.sets);  // already checked by PrepareBatch
  const size_t size = static_cast<size_t>(shard_frames);
  for (size_t i = 0; i < summary.results.size(); ++i) {
    const BatchSession& s = summary.results[i].session;
    SessionInfo session;
    try {
      session = ReadSession(s.path, config.decode);
    } catch (const Error& e) {
      log->Debug("batch: {} not sharded: {}", s.relative, e.what());
      continue;
    }
    const size_t n = session.frames.size();
    if (n <= size) continue;
    const bool pairs = !RegistrationStage::WhyNotPairwise(config.registration, session).has_value();
    for (size_t first = 0; first < n; first += size) shards.push_back({i, first, std::min(n, first + size), pairs});
    log->Info("batch: {}: {} frames in {} shard(s) of {}{}", s.relative, n, (n + size - 1) / size, size,
              pairs ? " (per-frame stages and registration pairs)" : " (per-frame stages)");
  }
  return shards;
}

nlohmann::json PlanJson(const BatchOptions& options, const BatchSummary& summary, const SlurmOptions& slurm,
                        const std::vector<Shard>& shard_list) {
  nlohmann::json sessions = nlohmann::json::array();
  for (const SessionResult& r : summary.results)
    sessions.push_back({{"path", r.session.path.string()},
                        {"relative", r.session.relative},
                        {"run_name", r.session.run_name}});
  nlohmann::json skipped = nlohmann::json::array();
  for (const SkippedFolder& f : summary.skipped) skipped.push_back({{"relative", f.relative}, {"reason", f.reason}});
  nlohmann::json shards = nlohmann::json::array();
  for (const Shard& sh : shard_list)
    shards.push_back({{"session", sh.session}, {"first", sh.first}, {"end", sh.end}, {"pairs", sh.pairs}});
  return {{"version", kPlanVersion},
          {"shards", shards},
          {"root", summary.root.string()},
          {"work", summary.work.string()},
          {"executable", options.executable.string()},
          {"config", options.config.string()},
          {"sets", options.sets},
          {"jobs", summary.jobs},
          {"cpus_per_task", slurm.cpus_per_task},
          {"submitted_unix", static_cast<double>(std::time(nullptr))},
          {"sessions", sessions},
          {"skipped", skipped}};
}

// The plan back as options and a pending summary. Throws InputError naming the file and key.
struct Plan {
  BatchOptions options;
  BatchSummary summary;
  std::vector<Shard> shards;
  double submitted_unix = 0;
};

Plan ReadPlan(const fs::path& file) {
  const std::optional<std::string> text = TryReadFile(file);
  if (!text) throw InputError(fmt::format("{}: cannot read the batch plan", file.string()));
  Plan p;
  try {
    const nlohmann::json j = nlohmann::json::parse(*text);
    if (j.at("version").get<int>() != kPlanVersion)
      throw InputError(fmt::format("{}: plan version {} is not {} (written by another recon version)", file.string(),
                                   j.at("version").get<int>(), kPlanVersion));
    p.summary.root = j.at("root").get<std::string>();
    p.summary.work = j.at("work").get<std::string>();
    p.summary.jobs = j.at("jobs").get<int>();
    p.summary.threads_per_job = j.at("cpus_per_task").get<int>();
    p.submitted_unix = j.at("submitted_unix").get<double>();
    p.options.root = p.summary.root;
    p.options.work = p.summary.work;
    p.options.executable = j.at("executable").get<std::string>();
    p.options.config = j.at("config").get<std::string>();
    p.options.sets = j.at("sets").get<std::vector<std::string>>();
    for (const nlohmann::json& s : j.at("sessions")) {
      SessionResult r;
      r.session.path = s.at("path").get<std::string>();
      r.session.relative = s.at("relative").get<std::string>();
      r.session.run_name = s.at("run_name").get<std::string>();
      r.log_file = p.summary.work / "batch" / "logs" / (r.session.run_name + ".log");
      p.summary.results.push_back(r);
    }
    for (const nlohmann::json& s : j.at("skipped"))
      p.summary.skipped.push_back({s.at("relative").get<std::string>(), s.at("reason").get<std::string>()});
    for (const nlohmann::json& s : j.at("shards")) {
      Shard sh{s.at("session").get<size_t>(), s.at("first").get<size_t>(), s.at("end").get<size_t>(),
               s.at("pairs").get<bool>()};
      if (sh.session >= p.summary.results.size() || sh.first >= sh.end)
        throw InputError(fmt::format("{}: shard of session {} frames {}:{} is not a shard of the plan's sessions",
                                     file.string(), sh.session, sh.first, sh.end));
      p.shards.push_back(sh);
    }
  } catch (const nlohmann::json::exception& e) {
    throw InputError(fmt::format("{}: not a batch plan: {}", file.string(), e.what()));
  }
  return p;
}

nlohmann::json ResultJson(const SessionResult& r) {
  return {{"run_name", r.session.run_name},
          {"status", r.status},
          {"exit_code", r.exit_code},
          {"error", r.error},
          {"frames", r.frames ? nlohmann::json(*r.frames) : nlohmann::json()},
          {"ate_rmse_m", r.ate_rmse_m ? nlohmann::json(*r.ate_rmse_m) : nlohmann::json()},
          {"seconds", r.seconds}};
}

// Reads a task's result into r; false when there is none (or it is unreadable: counted as none).
bool ReadResult(const fs::path& file, SessionResult* r) {
  const std::optional<std::string> text = TryReadFile(file);
  if (!text) return false;
  try {
    const nlohmann::json j = nlohmann::json::parse(*text);
    r->status = j.at("status").get<std::string>();
    r->exit_code = j.at("exit_code").get<int>();
    r->error = j.at("error").get<std::string>();
    if (j.at("frames").is_number()) r->frames = j["frames"].get<int>();
    if (j.at("ate_rmse_m").is_number()) r->ate_rmse_m = j["ate_rmse_m"].get<double>();
    r->seconds = j.at("seconds").get<double>();
  } catch (const nlohmann::json::exception&) {
    return false;
  }
  return r->status == "ok" || r->status == "failed";
}

// The task's index: Slurm's array task id (SLURM_ARRAY_TASK_ID), else a Kubernetes Indexed Job's
// completion index (JOB_COMPLETION_INDEX); checked against `count` tasks.
size_t TaskIndex(const char* flag, const fs::path& plan_file, size_t count, const char* what) {
  const char* variable = "SLURM_ARRAY_TASK_ID";
  const char* index_text = std::getenv(variable);
  if (index_text == nullptr) index_text = std::getenv(variable = "JOB_COMPLETION_INDEX");
  if (index_text == nullptr)
    throw UsageError(fmt::format("batch {}: neither SLURM_ARRAY_TASK_ID nor JOB_COMPLETION_INDEX is set (this runs "
                                 "as a Slurm array task or a Kubernetes Indexed Job's pod)",
                                 flag));
  char* end = nullptr;
  const long index = std::strtol(index_text, &end, 10);
  if (*index_text == '\0' || *end != '\0' || index < 0 || static_cast<size_t>(index) >= count)
    throw UsageError(fmt::format("batch {}: {}={} is not a task of {} ({} {})", flag, variable, index_text,
                                 plan_file.string(), count, what));
  return static_cast<size_t>(index);
}

// A task's `recon run` takes the CPUs Slurm allocated (SLURM_CPUS_PER_TASK, which the run reads);
// elsewhere (a pod, whose CPU limit the run cannot see) the plan's CPUs per task.
void AddThreads(const BatchSummary& summary, std::vector<std::string>* args) {
  if (std::getenv("SLURM_CPUS_PER_TASK") == nullptr)
    args->insert(args->end(), {"--threads", std::to_string(summary.threads_per_job)});
}

// A job script; `session_task`: the arrays', which take --cpus-per-task and --mem (the summary job
// takes one CPU and the default memory).
std::string Script(const std::string& job_name, const fs::path& output, const SlurmOptions& slurm, bool session_task,
                   const std::vector<std::string>& command) {
  const int cpus = session_task ? slurm.cpus_per_task : 1;
  std::string s = "#!/bin/sh\n";
  s += fmt::format("#SBATCH --job-name={}\n", job_name);
  s += fmt::format("#SBATCH --output={}\n", output.string());
  s += fmt::format("#SBATCH --cpus-per-task={}\n", cpus);
  if (!slurm.partition.empty()) s += fmt::format("#SBATCH --partition={}\n", slurm.partition);
  if (!slurm.time.empty()) s += fmt::format("#SBATCH --time={}\n", slurm.time);
  if (!slurm.mem.empty() && session_task) s += fmt::format("#SBATCH --mem={}\n", slurm.mem);
  s += "# Written by recon batch --engine slurm.\n";
  s += "exec " + ShellLine(command) + "\n";
  return s;
}

}  // namespace

void SlurmOptions::Check() const {
  if (cpus_per_task < 1)
    throw UsageError(fmt::format("batch: --cpus-per-task must be at least 1 (got {})", cpus_per_task));
  if (max_running < 0) throw UsageError(fmt::format("batch: --max-running must be >= 0 (got {})", max_running));
}

SlurmSubmission SubmitSlurmBatch(const BatchOptions& options, const SlurmOptions& slurm, Logger* log) {
  slurm.Check();
  BatchOptions opts = options;
  opts.jobs = 1;  // not used by the Slurm engine (--max-running is its limit)
  const int at_once = slurm.max_running > 0 ? slurm.max_running : std::numeric_limits<int>::max();
  BatchSummary summary = PrepareBatch(opts, at_once, [&](int) { return slurm.cpus_per_task; }, log, !slurm.dry_run);
  const fs::path dir = SlurmDir(summary.work);
  const fs::path plan = dir / "plan.json";
  const fs::path logs = summary.work / "batch" / "logs";

  const std::vector<Shard> shards = PlanShards(options, summary, slurm.shard_frames, log);

  SlurmSubmission sub;
  sub.sessions = summary.results.size();
  sub.shards = shards.size();
  sub.shard_script = Script("recon-batch-shard", logs / "slurm-%A_%a-shard.out", slurm, true,
                            {options.executable.string(), "batch", "--slurm-shard", plan.string()});
  if (!shards.empty()) {
    std::string range = fmt::format("--array=0-{}", shards.size() - 1);
    if (slurm.max_running > 0) range += fmt::format("%{}", slurm.max_running);
    sub.shard_command = {"sbatch", "--parsable", range};
    sub.shard_command.insert(sub.shard_command.end(), slurm.sbatch_args.begin(), slurm.sbatch_args.end());
    sub.shard_command.push_back((dir / "shards.sbatch").string());
  }
  sub.array_script = Script("recon-batch", logs / "slurm-%A_%a.out", slurm, true,
                            {options.executable.string(), "batch", "--slurm-task", plan.string()});
  sub.summary_script = Script("recon-batch-summary", logs / "slurm-%j-summary.out", slurm, false,
                              {options.executable.string(), "batch", "--slurm-summary", plan.string()});
  std::string array = fmt::format("--array=0-{}", sub.sessions - 1);
  if (slurm.max_running > 0) array += fmt::format("%{}", slurm.max_running);
  sub.array_command = {"sbatch", "--parsable", array};
  if (!shards.empty()) sub.array_command.push_back("--dependency=afterany:SHARD_JOB_ID");
  sub.array_command.insert(sub.array_command.end(), slurm.sbatch_args.begin(), slurm.sbatch_args.end());
  sub.array_command.push_back((dir / "array.sbatch").string());
  sub.summary_command = {"sbatch", "--parsable", "--dependency=afterany:ARRAY_JOB_ID"};
  sub.summary_command.insert(sub.summary_command.end(), slurm.sbatch_args.begin(), slurm.sbatch_args.end());
  sub.summary_command.push_back((dir / "summary.sbatch").string());
  if (slurm.dry_run) return sub;

  // A resubmission starts from no results (the sessions that finished before are cache hits).
  std::error_code ec;
  fs::remove_all(dir / "results", ec);
  CreateDirectories(dir / "results");
  WriteFileAtomic(plan, PlanJson(options, summary, slurm, shards).dump(1) + "\n");
  WriteFileAtomic(dir / "array.sbatch", sub.array_script);
  WriteFileAtomic(dir / "summary.sbatch", sub.summary_script);
  // --parsable prints "jobid" or "jobid;cluster".
  auto job_id = [](const std::string& out) { return out.substr(0, out.find(';')); };
  if (!shards.empty()) {
    WriteFileAtomic(dir / "shards.sbatch", sub.shard_script);
    sub.shard_job = job_id(RunSlurmCommand(sub.shard_command, dir / "sbatch.out"));
    sub.array_command[3] = "--dependency=afterany:" + sub.shard_job;
    log->Info("batch: submitted {} shard task(s) as Slurm array job {}; the session tasks start after it",
              shards.size(), sub.shard_job);
  }
  sub.array_job = job_id(RunSlurmCommand(sub.array_command, dir / "sbatch.out"));
  sub.summary_command[2] = "--dependency=afterany:" + sub.array_job;
  sub.summary_job = job_id(RunSlurmCommand(sub.summary_command, dir / "sbatch.out"));
  log->Info("batch: submitted {} session(s) as Slurm array job {} (tasks 0-{}), summary job {} after it",
            sub.sessions, sub.array_job, sub.sessions - 1, sub.summary_job);
  log->Info("batch: follow with: squeue -j {}{},{}   logs: {}   summary: {}",
            sub.shard_job.empty() ? "" : sub.shard_job + ",", sub.array_job, sub.summary_job,
            logs.string(), (summary.work / "batch" / "summary.json").string());
  if (!slurm.wait) return sub;

  // Until squeue no longer lists the summary job (it is done, failed or cancelled).
  const fs::path squeue_out = dir / "squeue.out";
  for (;;) {
    std::string out;
    try {
      out = RunSlurmCommand({"squeue", "-h", "-j", sub.summary_job, "-o", "%T"}, squeue_out);
    } catch (const IoError& e) {
      // A job that has left slurmctld's memory (MinJobAge) is "invalid" to squeue: it has ended.
      if (std::string(e.what()).find("Invalid job id") != std::string::npos) break;
      throw;
    }
    if (out.empty()) break;
    std::this_thread::sleep_for(std::chrono::seconds(2));
  }
  const std::optional<std::string> text = TryReadFile(summary.work / "batch" / "summary.json");
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(text.value_or(""));
    sub.exit_code = j.at("exit_code").get<int>();
    // The summary PrepareBatch wrote at submission lists every session as pending.
    for (const nlohmann::json& s : j.at("sessions"))
      if (s.at("status") == "pending") throw std::runtime_error("pending");
  } catch (const std::exception&) {
    throw IoError(fmt::format("batch: the summary job {} ended without writing {} (cancelled? see {})",
                              sub.summary_job, (summary.work / "batch" / "summary.json").string(),
                              (logs / ("slurm-" + sub.summary_job + "-summary.out")).string()));
  }
  log->Info("batch: {} ok, {} failed; summary in {}", j.value("ok", 0), j.value("failed", 0),
            (summary.work / "batch" / "summary.json").string());
  return sub;
}

int RunSlurmShard(const fs::path& plan_file, Logger* log) {
  const Plan plan = ReadPlan(plan_file);
  const size_t index = TaskIndex("--slurm-shard", plan_file, plan.shards.size(), "shards");
  const Shard& sh = plan.shards[index];
  const SessionResult& r = plan.summary.results[sh.session];
  const std::string name = sh.RunName(r.session.run_name);
  std::vector<std::string> args = SessionRunArgs(plan.options, plan.summary, r, false);
  args[6] = name;  // --name
  AddThreads(plan.summary, &args);
  args.insert(args.end(), {sh.pairs ? "--pairs" : "--frames", fmt::format("{}:{}", sh.first, sh.end)});
  const fs::path log_file = plan.summary.work / "batch" / "logs" / (name + ".log");
  log->Info("batch shard {}: {} frames {} to {}", index, r.session.run_name, sh.first, sh.end - 1);
  const int status = RunLogged(args, log_file);
  const int code = WIFEXITED(status) ? WEXITSTATUS(status) : static_cast<int>(ExitCode::kInternal);
  if (code == 0) log->Info("batch shard {}: {}: ok", index, name);
  else log->Warn("batch shard {}: {}: FAILED (exit {}; the session task computes what is missing; log: {})", index,
                 name, code, log_file.string());
  return code;
}

int RunSlurmTask(const fs::path& plan_file, Logger* log) {
  Plan plan = ReadPlan(plan_file);
  const size_t index = TaskIndex("--slurm-task", plan_file, plan.summary.results.size(), "sessions");
  SessionResult& r = plan.summary.results[index];
  log->Info("batch task {}: {} ({})", index, r.session.run_name, r.session.path.string());
  const auto start = std::chrono::steady_clock::now();
  std::vector<std::string> args = SessionRunArgs(plan.options, plan.summary, r, false);
  AddThreads(plan.summary, &args);
  const int status = RunLogged(args, r.log_file);
  CompleteSession(plan.options.executable, plan.summary.work, status, SecondsSince(start), &r, log);
  WriteFileAtomic(ResultFile(plan_file, r.session.run_name), ResultJson(r).dump(1) + "\n");
  if (r.status == "ok")
    log->Info("batch task {}: {}: ok, {} frames, {:.1f} s", index, r.session.run_name, r.frames.value_or(0), r.seconds);
  else
    log->Warn("batch task {}: {}: FAILED (exit {}): {} (log: {})", index, r.session.run_name, r.exit_code, r.error,
              r.log_file.string());
  return r.exit_code;
}

int RunSlurmSummary(const fs::path& plan_file, Logger* log) {
  Plan plan = ReadPlan(plan_file);
  BatchSummary& summary = plan.summary;
  for (SessionResult& r : summary.results) {
    if (ReadResult(ResultFile(plan_file, r.session.run_name), &r)) continue;
    r.status = "failed";
    r.exit_code = static_cast<int>(ExitCode::kInternal);
    r.error = "its Slurm task did not finish (cancelled, out of time or memory, or its node failed): see the "
              "task's logs/slurm-*.out; resubmitting the batch resumes from the cache";
  }
  summary.seconds = std::max(0.0, static_cast<double>(std::time(nullptr)) - plan.submitted_unix);
  summary.exit_code = BatchExitCode(summary.results);
  WriteBatchSummary(summary);
  size_t failed = 0;
  for (const SessionResult& r : summary.results) failed += r.status == "failed";
  log->Info("batch: {} ok, {} failed; summary in {}", summary.results.size() - failed, failed,
            (summary.work / "batch" / "summary.json").string());
  return summary.exit_code;
}

namespace {

// A YAML scalar: JSON's quoting is valid YAML.
std::string Quoted(const std::string& s) { return nlohmann::json(s).dump(); }

std::string FlowList(const std::vector<std::string>& items) {
  std::string out;
  for (const std::string& i : items) out += (out.empty() ? "" : ", ") + Quoted(i);
  return "[" + out + "]";
}

// Slurm's --mem (a number of megabytes, or with K, M, G or T: binary units) as a Kubernetes quantity.
std::string KubernetesMemory(const std::string& mem) {
  size_t digits = 0;
  while (digits < mem.size() && std::isdigit(static_cast<unsigned char>(mem[digits]))) ++digits;
  const std::string unit = mem.substr(digits);
  if (digits == 0 || unit.size() > 1 || (unit.size() == 1 && std::string("KMGTkmgt").find(unit) == std::string::npos))
    throw UsageError(fmt::format("batch: --mem {}: expected a number of megabytes, or one with K, M, G or T", mem));
  return mem.substr(0, digits) + (unit.empty() ? std::string("M") : std::string(1, static_cast<char>(std::toupper(unit[0])))) + "i";
}

bool IsDnsLabel(const std::string& s) {
  if (s.empty() || s.size() > 50 || s.front() == '-' || s.back() == '-') return false;
  for (char c : s)
    if (!(std::islower(static_cast<unsigned char>(c)) || std::isdigit(static_cast<unsigned char>(c)) || c == '-'))
      return false;
  return true;
}

// One Job. `indexed`: completionMode Indexed with `completions` indexes, each retried once for a pod
// that died (node lost, killed out of memory) but not for exit codes 2 (bad flags or config) and 3
// (bad input), where a retry would fail again; evictions and preemptions are retried without counting.
std::string JobYaml(const std::string& name, const std::string& batch, bool indexed, size_t completions,
                    int parallelism, int cpus, const std::string& memory, const KubernetesOptions& k8s,
                    const std::vector<std::string>& command) {
  std::string y = "# Written by recon batch --engine kubernetes.\n";
  y += "apiVersion: batch/v1\nkind: Job\nmetadata:\n";
  y += fmt::format("  name: {}\n  labels:\n    app.kubernetes.io/name: recon\n    recon/batch: {}\n", name, batch);
  y += "spec:\n";
  if (indexed) {
    y += fmt::format("  completionMode: Indexed\n  completions: {}\n  parallelism: {}\n", completions,
                     std::min<size_t>(completions, static_cast<size_t>(parallelism)));
    y += "  # One index per task; JOB_COMPLETION_INDEX tells the pod which (Kubernetes 1.29 or later).\n";
    y += "  backoffLimitPerIndex: 1  # a pod that crashed or was killed (out of memory): retried once\n";
    y += fmt::format("  maxFailedIndexes: {}  # a failed session does not stop the others\n", completions);
    y += "  podFailurePolicy:\n    rules:\n";
    y += "    # Exit code 2 (bad flags or config) and 3 (bad input) would fail again: not retried.\n";
    y += "    - action: FailIndex\n      onExitCodes:\n        containerName: recon\n        operator: In\n"
         "        values: [2, 3]\n";
    y += "    # Evicted or preempted: retried without counting against the limit.\n";
    y += "    - action: Ignore\n      onPodConditions:\n      - type: DisruptionTarget\n";
  } else {
    y += "  backoffLimit: 2\n";
  }
  y += "  template:\n    metadata:\n      labels:\n";
  y += fmt::format("        recon/batch: {}\n", batch);
  y += "    spec:\n      restartPolicy: Never\n      containers:\n      - name: recon\n";
  y += fmt::format("        image: {}\n", Quoted(k8s.image));
  y += fmt::format("        command: {}\n", FlowList(command));
  y += "        resources:\n";
  const std::string resources = fmt::format("{{cpu: \"{}\"{}}}", cpus, memory.empty() ? "" : ", memory: " + Quoted(memory));
  y += fmt::format("          requests: {}\n          limits: {}\n", resources, resources);
  y += "        # ROOT and WORK at the paths the plan names: the cache is shared by every pod.\n";
  y += fmt::format("        volumeMounts:\n        - name: shared\n          mountPath: {}\n",
                   Quoted(k8s.mount_path.string()));
  y += fmt::format("      volumes:\n      - name: shared\n        persistentVolumeClaim:\n          claimName: {}\n",
                   Quoted(k8s.volume_claim));
  return y;
}

// True when `path` is `dir` or below it (both absolute and normal).
bool Under(const fs::path& path, const fs::path& dir) {
  auto p = path.begin();
  for (auto d = dir.begin(); d != dir.end(); ++d, ++p) {
    if (d->empty()) continue;  // a trailing separator
    if (p == path.end() || *p != *d) return false;
  }
  return true;
}

fs::path CommonParent(const fs::path& a, const fs::path& b) {
  fs::path out;
  for (auto i = a.begin(), j = b.begin(); i != a.end() && j != b.end() && *i == *j; ++i, ++j) out /= *i;
  return out;
}

}  // namespace

void KubernetesOptions::Check() const {
  if (image.empty()) throw UsageError("batch --engine kubernetes: --image is required (the image holding recon)");
  if (volume_claim.empty())
    throw UsageError("batch --engine kubernetes: --volume-claim is required (the PersistentVolumeClaim holding ROOT "
                     "and WORK)");
  if (!job_name.empty() && !IsDnsLabel(job_name))
    throw UsageError(fmt::format("batch: --job-name {}: lower-case letters, digits and '-', at most 50 characters",
                                 job_name));
}

KubernetesBatch WriteKubernetesBatch(const BatchOptions& options, const SlurmOptions& slurm,
                                     const KubernetesOptions& k8s_in, Logger* log) {
  slurm.Check();
  k8s_in.Check();
  KubernetesOptions k8s = k8s_in;
  const std::string memory = slurm.mem.empty() ? "" : KubernetesMemory(slurm.mem);
  BatchOptions opts = options;
  opts.jobs = 1;
  const int at_once = slurm.max_running > 0 ? slurm.max_running : std::numeric_limits<int>::max();
  BatchSummary summary = PrepareBatch(opts, at_once, [&](int) { return slurm.cpus_per_task; }, log, false);
  if (k8s.mount_path.empty()) k8s.mount_path = CommonParent(summary.root, summary.work);
  k8s.mount_path = fs::absolute(k8s.mount_path).lexically_normal();
  for (const fs::path& p : {summary.root, summary.work})
    if (!Under(p, k8s.mount_path) || k8s.mount_path == "/")
      throw UsageError(fmt::format("batch --engine kubernetes: {} is not below the mount path {}: ROOT and WORK must "
                                   "both be on the volume (--mount-path)",
                                   p.string(), k8s.mount_path.string()));
  std::string batch = k8s.job_name;
  if (batch.empty()) batch = "recon-" + HashString(summary.work.string()).Hex().substr(0, 8);
  const std::vector<Shard> shards = PlanShards(options, summary, slurm.shard_frames, log);

  KubernetesBatch out;
  out.dir = summary.work / "batch" / "kubernetes";
  out.sessions = summary.results.size();
  out.shards = shards.size();
  const fs::path plan = out.dir / "plan.json";
  const std::string recon = k8s.recon_path.string();
  const int parallel = slurm.max_running > 0 ? slurm.max_running : static_cast<int>(std::max(out.sessions, out.shards));
  out.sessions_yaml = JobYaml(batch + "-sessions", batch, true, out.sessions, parallel, slurm.cpus_per_task, memory,
                              k8s, {recon, "batch", "--task", plan.string()});
  if (!shards.empty())
    out.shards_yaml = JobYaml(batch + "-shards", batch, true, out.shards, parallel, slurm.cpus_per_task, memory, k8s,
                              {recon, "batch", "--shard-task", plan.string()});
  out.summary_yaml =
      JobYaml(batch + "-summary", batch, false, 1, 1, 1, "", k8s, {recon, "batch", "--summary-task", plan.string()});
  std::string sh = "#!/bin/sh\n# Written by recon batch --engine kubernetes: applies the Jobs in order, each once the one before\n"
                   "# has ended, and exits with the batch's exit code (summary.json). Resubmitting deletes the old Jobs first;\n"
                   "# finished sessions are cache hits.\nset -e\ndir=$(dirname \"$0\")\n"
                   "wait_job() {  # until the Job has the condition Complete or Failed\n"
                   "  while :; do\n"
                   "    state=$(kubectl get job \"$1\" -o 'jsonpath={.status.conditions[?(@.status==\"True\")].type}')\n"
                   "    case \"$state\" in *Complete*|*Failed*) echo \"$1: $state\"; return 0 ;; esac\n"
                   "    sleep 10\n  done\n}\n";
  sh += fmt::format("kubectl delete job --ignore-not-found {0}-shards {0}-sessions {0}-summary\n", batch);
  if (!shards.empty()) sh += fmt::format("kubectl apply -f \"$dir/shards.yaml\"\nwait_job {}-shards\n", batch);
  sh += fmt::format("kubectl apply -f \"$dir/sessions.yaml\"\nwait_job {0}-sessions\n"
                    "kubectl apply -f \"$dir/summary.yaml\"\nwait_job {0}-summary\n", batch);
  sh += fmt::format("code=$(sed -n 's/^ \"exit_code\": *\\([0-9]*\\).*/\\1/p' {})\nexit \"${{code:-1}}\"\n",
                    ShellQuote((summary.work / "batch" / "summary.json").string()));
  out.submit_sh = sh;
  if (slurm.dry_run) return out;

  CreateDirectories(summary.work / "batch" / "logs");
  WriteBatchSummary(summary);  // every session pending
  std::error_code ec;
  fs::remove_all(out.dir / "results", ec);
  CreateDirectories(out.dir / "results");
  BatchOptions in_image = options;
  in_image.executable = k8s.recon_path;
  WriteFileAtomic(plan, PlanJson(in_image, summary, slurm, shards).dump(1) + "\n");
  WriteFileAtomic(out.dir / "sessions.yaml", out.sessions_yaml);
  if (!shards.empty()) WriteFileAtomic(out.dir / "shards.yaml", out.shards_yaml);
  WriteFileAtomic(out.dir / "summary.yaml", out.summary_yaml);
  WriteFileAtomic(out.dir / "submit.sh", out.submit_sh);
  fs::permissions(out.dir / "submit.sh", fs::perms::owner_exec | fs::perms::group_exec | fs::perms::others_exec,
                  fs::perm_options::add, ec);
  log->Info("batch: {} session(s){} as Kubernetes Jobs {}-*: manifests in {}", out.sessions,
            shards.empty() ? "" : fmt::format(" and {} shard(s)", shards.size()), batch, out.dir.string());
  log->Info("batch: submit with: sh {}   (kubectl apply of each Job in turn; the PVC {} mounted at {})",
            (out.dir / "submit.sh").string(), k8s.volume_claim, k8s.mount_path.string());
  return out;
}

}  // namespace recon
