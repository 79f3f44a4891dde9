#include "pipeline/run/slurm_batch.h"

#include <fmt/format.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <ctime>
#include <limits>
#include <nlohmann/json.hpp>
#include <thread>

#include "pipeline/core/error.h"
#include "pipeline/core/fs.h"
#include "pipeline/stage/context.h"

namespace recon {
namespace {

constexpr int kPlanVersion = 1;

fs::path SlurmDir(const fs::path& work) { return work / "batch" / "slurm"; }
fs::path ResultFile(const fs::path& work, const std::string& run_name) {
  return SlurmDir(work) / "results" / (run_name + ".json");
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

nlohmann::json PlanJson(const BatchOptions& options, const BatchSummary& summary, const SlurmOptions& slurm) {
  nlohmann::json sessions = nlohmann::json::array();
  for (const SessionResult& r : summary.results)
    sessions.push_back({{"path", r.session.path.string()},
                        {"relative", r.session.relative},
                        {"run_name", r.session.run_name}});
  nlohmann::json skipped = nlohmann::json::array();
  for (const SkippedFolder& f : summary.skipped) skipped.push_back({{"relative", f.relative}, {"reason", f.reason}});
  return {{"version", kPlanVersion},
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

// A job script; `session_task`: the array's, which takes --cpus-per-task and --mem (the summary job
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

  SlurmSubmission sub;
  sub.sessions = summary.results.size();
  sub.array_script = Script("recon-batch", logs / "slurm-%A_%a.out", slurm, true,
                            {options.executable.string(), "batch", "--slurm-task", plan.string()});
  sub.summary_script = Script("recon-batch-summary", logs / "slurm-%j-summary.out", slurm, false,
                              {options.executable.string(), "batch", "--slurm-summary", plan.string()});
  std::string array = fmt::format("--array=0-{}", sub.sessions - 1);
  if (slurm.max_running > 0) array += fmt::format("%{}", slurm.max_running);
  sub.array_command = {"sbatch", "--parsable", array};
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
  WriteFileAtomic(plan, PlanJson(options, summary, slurm).dump(1) + "\n");
  WriteFileAtomic(dir / "array.sbatch", sub.array_script);
  WriteFileAtomic(dir / "summary.sbatch", sub.summary_script);
  // --parsable prints "jobid" or "jobid;cluster".
  auto job_id = [](const std::string& out) { return out.substr(0, out.find(';')); };
  sub.array_job = job_id(RunSlurmCommand(sub.array_command, dir / "sbatch.out"));
  sub.summary_command[2] = "--dependency=afterany:" + sub.array_job;
  sub.summary_job = job_id(RunSlurmCommand(sub.summary_command, dir / "sbatch.out"));
  log->Info("batch: submitted {} session(s) as Slurm array job {} (tasks 0-{}), summary job {} after it",
            sub.sessions, sub.array_job, sub.sessions - 1, sub.summary_job);
  log->Info("batch: follow with: squeue -j {},{}   logs: {}   summary: {}", sub.array_job, sub.summary_job,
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

int RunSlurmTask(const fs::path& plan_file, Logger* log) {
  const char* index_text = std::getenv("SLURM_ARRAY_TASK_ID");
  if (index_text == nullptr)
    throw UsageError("batch --slurm-task: SLURM_ARRAY_TASK_ID is not set (this runs as a Slurm array task)");
  Plan plan = ReadPlan(plan_file);
  char* end = nullptr;
  const long index = std::strtol(index_text, &end, 10);
  if (*end != '\0' || index < 0 || static_cast<size_t>(index) >= plan.summary.results.size())
    throw UsageError(fmt::format("batch --slurm-task: SLURM_ARRAY_TASK_ID={} is not a task of {} ({} sessions)",
                                 index_text, plan_file.string(), plan.summary.results.size()));
  SessionResult& r = plan.summary.results[static_cast<size_t>(index)];
  log->Info("batch task {}: {} ({})", index, r.session.run_name, r.session.path.string());
  const auto start = std::chrono::steady_clock::now();
  const int status = RunLogged(SessionRunArgs(plan.options, plan.summary, r, false), r.log_file);
  CompleteSession(plan.options.executable, plan.summary.work, status, SecondsSince(start), &r, log);
  WriteFileAtomic(ResultFile(plan.summary.work, r.session.run_name), ResultJson(r).dump(1) + "\n");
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
    if (ReadResult(ResultFile(summary.work, r.session.run_name), &r)) continue;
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

}  // namespace recon
