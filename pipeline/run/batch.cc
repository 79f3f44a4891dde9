#include "pipeline/run/batch.h"

#include <fcntl.h>
#include <fmt/format.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <thread>

#include "pipeline/core/error.h"
#include "pipeline/core/fs.h"
#include "pipeline/core/text.h"
#include "pipeline/manifest/run_manifest.h"
#include "pipeline/stage/context.h"
#include "pipeline/run/pipeline_config.h"
#include "pipeline/run/run_folder.h"

extern char** environ;  // the process environment, passed on to the children

namespace recon {
namespace {

using Clock = std::chrono::steady_clock;

}  // namespace

pid_t SpawnSession(const std::vector<std::string>& args, const fs::path& log_file) {
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 0, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_addopen(&actions, 1, log_file.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_adddup2(&actions, 1, 2);
  std::vector<char*> argv;
  for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  pid_t pid = -1;
  const int rc = ::posix_spawn(&pid, args[0].c_str(), &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (rc != 0) throw IoError(fmt::format("{}: cannot start a child process: {}", args[0], std::strerror(rc)));
  return pid;
}

int RunLogged(const std::vector<std::string>& args, const fs::path& log_file) {
  const pid_t pid = SpawnSession(args, log_file);
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  return status;
}

namespace {

// The child's error line: its last "recon: error: ..." line, else its last line.
std::string ErrorLine(const fs::path& log_file) {
  const std::string text = TryReadFile(log_file).value_or("");
  std::string last, error;
  size_t start = 0;
  while (start < text.size()) {
    size_t end = text.find('\n', start);
    if (end == std::string::npos) end = text.size();
    const std::string line = text.substr(start, end - start);
    if (!line.empty()) last = line;
    constexpr const char* kPrefix = "recon: error: ";
    if (line.rfind(kPrefix, 0) == 0) error = line.substr(std::strlen(kPrefix));
    start = end + 1;
  }
  return error.empty() ? last : error;
}

// Frames and ATE from the run.json a successful child wrote; false when it is unreadable.
bool ReadRunOutcome(const fs::path& run_dir, SessionResult* r) {
  const std::optional<RunManifest> m = TryReadManifest(run_dir / kRunManifestName);
  if (!m) return false;
  if (m->frames_used) r->frames = static_cast<int>(*m->frames_used);
  const nlohmann::json& metrics = m->metrics;
  if (metrics.contains("ate_m") && metrics["ate_m"].is_object() && metrics["ate_m"].contains("rmse") &&
      metrics["ate_m"]["rmse"].is_number())
    r->ate_rmse_m = metrics["ate_m"]["rmse"].get<double>();
  return true;
}

// A failed session's record, relative to WORK/batch/ (WORK/runs/NAME.failed/run.failed.json), or ""
// when the session did not fail or failed before its run began (e.g. its folder could not be read).
std::string FailedManifest(const BatchSummary& summary, const SessionResult& r) {
  if (r.status != "failed") return "";
  const std::string rel = "runs/" + r.session.run_name + kFailedRunSuffix + "/" + kFailedManifestName;
  std::error_code ec;
  return fs::is_regular_file(summary.work / rel, ec) ? "../" + rel : "";
}

std::string CsvField(const std::string& s) {
  if (s.find_first_of(",\"\n\r") == std::string::npos) return s;
  std::string out = "\"";
  for (char c : s) out += c == '"' ? std::string("\"\"") : std::string(1, c);
  return out + "\"";
}


}  // namespace

void BatchOptions::Check() const {
  if (jobs < 1) throw UsageError(fmt::format("batch: --jobs must be at least 1 (got {})", jobs));
  if (threads < 0) throw UsageError(fmt::format("batch: --threads must be >= 0 (got {})", threads));
  if (executable.empty()) throw UsageError("batch: no recon executable to run the sessions with");
}

int BatchExitCode(const std::vector<SessionResult>& results) {
  for (const SessionResult& r : results)
    if (r.status == "failed") return r.exit_code > 0 ? r.exit_code : static_cast<int>(ExitCode::kInternal);
  return 0;
}

BatchSummary PrepareBatch(const BatchOptions& options, int jobs_wanted,
                          const std::function<int(int jobs)>& threads_per_job, Logger* log, bool write) {
  options.Check();
  PipelineConfig config;  // validated here so that a bad --config/--set fails once, before any run
  const ConfigLoader loader = LoadConfig(&config, options.config, options.sets);
  for (const std::string& w : loader.warnings()) log->Warn("{}", w);
  BatchSummary summary;
  summary.root = fs::absolute(options.root).lexically_normal();
  summary.work = fs::absolute(options.work).lexically_normal();
  FoundSessions found = FindSessions(summary.root, summary.work);
  summary.skipped = std::move(found.skipped);
  const std::vector<BatchSession>& sessions = found.sessions;
  // First, so that a count short of what the user put under ROOT is explained before the runs scroll
  // by; not when ROOT is itself a session (its rgb/ and depth/ are no news: the error says what to do).
  const bool root_is_session = sessions.empty() && LooksLikeSession(summary.root);
  for (const SkippedFolder& f : summary.skipped)
    if (!root_is_session) log->Warn("batch: skipping {}: {}", f.relative, f.reason);
  if (sessions.empty())
    throw InputError(fmt::format(
        "{}: no session folders one or two levels below (expected rgb.txt + depth.txt, or "
        "color/ + depth/){}",
        summary.root.string(), root_is_session ? "; it is itself a session: use recon run" : ""));
  const int jobs = std::min<int>(jobs_wanted, static_cast<int>(sessions.size()));
  summary.jobs = jobs;
  summary.threads_per_job = threads_per_job(jobs);
  for (const BatchSession& s : sessions) {
    SessionResult r;
    r.session = s;
    r.log_file = summary.work / "batch" / "logs" / (s.run_name + ".log");
    summary.results.push_back(r);
  }
  if (write) {
    CreateDirectories(summary.work / "batch" / "logs");
    WriteBatchSummary(summary);
  }
  log->Info("batch: {} session(s) under {}{}; {} at a time, {} thread(s) each; work directory {}", sessions.size(),
            summary.root.string(),
            summary.skipped.empty() ? "" : fmt::format(" ({} folder(s) skipped, see above)", summary.skipped.size()),
            jobs, summary.threads_per_job, summary.work.string());
  return summary;
}

std::vector<std::string> SessionRunArgs(const BatchOptions& options, const BatchSummary& summary,
                                        const SessionResult& r, bool pass_threads) {
  std::vector<std::string> args = {options.executable.string(), "run", r.session.path.string(), "--work",
                                   summary.work.string(), "--name", r.session.run_name};
  if (pass_threads) args.insert(args.end(), {"--threads", std::to_string(summary.threads_per_job)});
  if (!options.config.empty()) args.insert(args.end(), {"--config", options.config.string()});
  for (const std::string& s : options.sets) args.insert(args.end(), {"--set", s});
  return args;
}

void CompleteSession(const fs::path& executable, const fs::path& work, int wait_status, double seconds,
                     SessionResult* result, Logger* log) {
  SessionResult& r = *result;
  r.seconds = seconds;
  if (WIFEXITED(wait_status)) {
    r.exit_code = WEXITSTATUS(wait_status);
  } else {
    r.exit_code = static_cast<int>(ExitCode::kInternal);
    r.error = fmt::format("killed by signal {} ({})", WTERMSIG(wait_status), strsignal(WTERMSIG(wait_status)));
  }
  if (r.exit_code == 0 && !ReadRunOutcome(work / "runs" / r.session.run_name, &r)) {
    r.exit_code = static_cast<int>(ExitCode::kInternal);
    r.error = "the run reported success but its run.json is unreadable";
  }
  r.status = r.exit_code == 0 ? "ok" : "failed";
  if (r.status == "failed" && r.error.empty()) r.error = ErrorLine(r.log_file);
  if (r.status != "ok") return;
  // The run's report.html for the index; a report that cannot be written is a warning only.
  fs::path report_log = r.log_file;
  report_log.replace_extension(".report.log");
  const int report_status =
      RunLogged({executable.string(), "report", (work / "runs" / r.session.run_name).string()}, report_log);
  if (!WIFEXITED(report_status) || WEXITSTATUS(report_status) != 0)
    log->Warn("batch: {}: no report.html ({}; log: {})", r.session.run_name, ErrorLine(report_log),
              report_log.string());
}

BatchSummary RunBatch(const BatchOptions& options, Logger* log) {
  const int total_threads = options.threads > 0 ? options.threads : DefaultThreadCount();
  BatchSummary summary =
      PrepareBatch(options, options.jobs, [&](int jobs) { return std::max(1, total_threads / jobs); }, log);
  const size_t n_sessions = summary.results.size();
  const int jobs = summary.jobs;

  struct Child {
    size_t index;
    pid_t pid;
    Clock::time_point start;
  };
  const Clock::time_point batch_start = Clock::now();
  Clock::time_point last_status = batch_start;
  std::vector<Child> running;
  size_t next = 0, done = 0, failed = 0;
  auto finish = [&](const Child& c, int status) {
    SessionResult& r = summary.results[c.index];
    CompleteSession(options.executable, summary.work, status, SecondsSince(c.start), &r, log);
    ++done;
    failed += r.status == "failed";
    const std::string progress =
        fmt::format("batch [{}/{}{}]", done, n_sessions, failed ? fmt::format(", {} failed", failed) : "");
    if (r.status == "ok") {
      log->Info("{} {}: ok, {} frames{}, {:.1f} s", progress, r.session.run_name, r.frames.value_or(0),
                r.ate_rmse_m ? fmt::format(", ATE {:.4f} m", *r.ate_rmse_m) : "", r.seconds);
    } else {
      log->Warn("{} {}: FAILED (exit {}): {} (log: {})", progress, r.session.run_name, r.exit_code, r.error,
                r.log_file.string());
    }
    WriteBatchSummary(summary);
  };

  while (next < n_sessions || !running.empty()) {
    while (running.size() < static_cast<size_t>(jobs) && next < n_sessions) {
      const SessionResult& r = summary.results[next];
      const std::vector<std::string> args = SessionRunArgs(options, summary, r, true);
      log->Info("batch: start {} ({}/{}): {}", r.session.run_name, next + 1, n_sessions, r.session.path.string());
      running.push_back({next, SpawnSession(args, r.log_file), Clock::now()});
      summary.results[next].status = "running";
      ++next;
    }
    bool reaped = false;
    for (auto it = running.begin(); it != running.end();) {
      int status = 0;
      const pid_t rc = ::waitpid(it->pid, &status, WNOHANG);
      if (rc == 0 || (rc < 0 && errno == EINTR)) {
        ++it;
        continue;
      }
      if (rc < 0) status = 1 << 8;  // lost track of the child (should not happen): count it as exit code 1
      finish(*it, status);
      it = running.erase(it);
      reaped = true;
    }
    if (reaped) continue;
    if (SecondsSince(last_status) >= 30 && !running.empty()) {
      std::string list;
      for (const Child& c : running)
        list += fmt::format("{}{} ({:.0f} s)", list.empty() ? "" : ", ", summary.results[c.index].session.run_name,
                            SecondsSince(c.start));
      log->Info("batch: {}/{} done; running: {}", done, n_sessions, list);
      last_status = Clock::now();
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  summary.seconds = SecondsSince(batch_start);
  summary.exit_code = BatchExitCode(summary.results);
  WriteBatchSummary(summary);
  log->Info("batch: {} ok, {} failed in {:.1f} s; summary in {}", done - failed, failed, summary.seconds,
            (summary.work / "batch" / "summary.json").string());
  return summary;
}

std::string BatchSummaryCsv(const BatchSummary& summary) {
  std::string out = "session,run,frames,status,exit_code,ate_rmse_m,seconds,error,path\n";
  for (const SessionResult& r : summary.results)
    out += fmt::format("{},{},{},{},{},{},{:.3f},{},{}\n", CsvField(r.session.relative), CsvField(r.session.run_name),
                       r.frames ? std::to_string(*r.frames) : "", r.status,
                       r.exit_code >= 0 ? std::to_string(r.exit_code) : "",
                       r.ate_rmse_m ? fmt::format("{:.6f}", *r.ate_rmse_m) : "", r.seconds, CsvField(r.error),
                       CsvField(r.session.path.string()));
  for (const SkippedFolder& f : summary.skipped)
    out += fmt::format("{},,,skipped,,,,{},{}\n", CsvField(f.relative), CsvField(f.reason),
                       CsvField((summary.root / f.relative).string()));
  return out;
}

nlohmann::json BatchSummaryJson(const BatchSummary& summary) {
  nlohmann::json sessions = nlohmann::json::array();
  size_t ok = 0, failed = 0;
  for (const SessionResult& r : summary.results) {
    ok += r.status == "ok";
    failed += r.status == "failed";
    sessions.push_back({{"session", r.session.relative},
                        {"run", r.session.run_name},
                        {"path", r.session.path.string()},
                        {"frames", r.frames ? nlohmann::json(*r.frames) : nlohmann::json()},
                        {"status", r.status},
                        {"exit_code", r.exit_code >= 0 ? nlohmann::json(r.exit_code) : nlohmann::json()},
                        {"error", r.error},
                        {"ate_rmse_m", r.ate_rmse_m ? nlohmann::json(*r.ate_rmse_m) : nlohmann::json()},
                        {"seconds", r.seconds},
                        {"log", "logs/" + r.session.run_name + ".log"},
                        {"run_json", r.status == "ok" ? "../runs/" + r.session.run_name + "/run.json" : ""},
                        {"failed_json", FailedManifest(summary, r)}});
  }
  nlohmann::json skipped = nlohmann::json::array();
  for (const SkippedFolder& f : summary.skipped) skipped.push_back({{"path", f.relative}, {"reason", f.reason}});
  return {{"root", summary.root.string()},
          {"work", summary.work.string()},
          {"jobs", summary.jobs},
          {"threads_per_job", summary.threads_per_job},
          {"seconds", summary.seconds},
          {"sessions", sessions},
          {"ok", ok},
          {"failed", failed},
          {"skipped", skipped},
          {"exit_code", BatchExitCode(summary.results)}};
}

std::string BatchIndexHtml(const BatchSummary& summary) {
  std::string h =
      "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>recon batch</title><style>\n"
      "body { font: 14px/1.45 system-ui, sans-serif; margin: 2em auto; max-width: 1100px; color: #222; }\n"
      "table { border-collapse: collapse; width: 100%; } th, td { border-bottom: 1px solid #ddd; padding: .25em .6em;"
      " text-align: left; } th { background: #f4f4f4; } td.num { text-align: right; }\n"
      ".ok { color: #205020; } .failed { color: #a02800; font-weight: bold; } .skipped { color: #806000; }\n"
      "</style></head><body>\n";
  h += fmt::format("<h1>recon batch</h1>\n<p>{} &middot; work directory <code>{}</code> &middot; {:.1f} s</p>\n",
                   HtmlEscape(summary.root.string()), HtmlEscape(summary.work.string()), summary.seconds);
  h += "<table><tr><th>session</th><th>status</th><th>frames</th><th>ATE RMSE (m)</th><th>seconds</th>"
       "<th>exit</th><th>links</th><th>error</th></tr>\n";
  for (const SessionResult& r : summary.results) {
    const fs::path run_dir = summary.work / "runs" / r.session.run_name;
    std::string links;
    if (r.status == "ok" && fs::exists(run_dir / "report.html"))
      links += fmt::format("<a href=\"../runs/{}/report.html\">report</a> ", HtmlEscape(r.session.run_name));
    if (r.status == "ok")
      links += fmt::format("<a href=\"../runs/{}/run.json\">run.json</a> ", HtmlEscape(r.session.run_name));
    if (const std::string failed = FailedManifest(summary, r); !failed.empty())
      links += fmt::format("<a href=\"{}\">run.failed.json</a> ", HtmlEscape(failed));
    links += fmt::format("<a href=\"logs/{}.log\">log</a>", HtmlEscape(r.session.run_name));
    h += fmt::format(
        "<tr><td>{}</td><td class=\"{}\">{}</td><td class=\"num\">{}</td><td class=\"num\">{}</td>"
        "<td class=\"num\">{:.1f}</td><td class=\"num\">{}</td><td>{}</td><td>{}</td></tr>\n",
        HtmlEscape(r.session.relative), HtmlEscape(r.status), HtmlEscape(r.status),
        r.frames ? std::to_string(*r.frames) : "", r.ate_rmse_m ? fmt::format("{:.4f}", *r.ate_rmse_m) : "", r.seconds,
        r.exit_code >= 0 ? std::to_string(r.exit_code) : "", links, HtmlEscape(r.error));
  }
  for (const SkippedFolder& f : summary.skipped)
    h += fmt::format("<tr><td>{}</td><td class=\"skipped\">skipped</td><td></td><td></td><td></td><td></td><td></td>"
                     "<td>{}</td></tr>\n",
                     HtmlEscape(f.relative), HtmlEscape(f.reason));
  return h + "</table>\n</body></html>\n";
}

void WriteBatchSummary(const BatchSummary& summary) {
  const fs::path dir = summary.work / "batch";
  CreateDirectories(dir);
  WriteFileAtomic(dir / "summary.csv", BatchSummaryCsv(summary));
  WriteFileAtomic(dir / "summary.json", BatchSummaryJson(summary).dump(1) + "\n");
  WriteFileAtomic(dir / "index.html", BatchIndexHtml(summary));
}

}  // namespace recon
