#include <CLI/CLI.hpp>

#include <fmt/format.h>

#include <cstdio>
#include <limits>
#include <stdexcept>

#include "pipeline/cli/commands.h"
#include "pipeline/core/error.h"
#include "pipeline/core/log.h"
#include "pipeline/run/pipeline.h"

namespace recon {
namespace {

struct RunArgs {
  std::string session;
  std::string config;
  std::string work = "recon_work";
  std::vector<std::string> sets;
  std::string until;
  std::string frames, pairs;
  std::vector<std::string> force;
  int threads = -1;
  std::string name;
  bool print_config = false;
  bool quiet = false;
  bool verbose = false;
};

LogLevel ParseLevel(const std::string& s) {
  if (s == "debug") return LogLevel::kDebug;
  if (s == "warning") return LogLevel::kWarn;
  if (s == "error") return LogLevel::kError;
  return LogLevel::kInfo;
}

// "A:B" (frames A to B-1) or "A:" (A to the end); UsageError naming the flag otherwise.
FrameRange ParseRange(const std::string& text, const char* flag) {
  const auto number = [&](const std::string& part, size_t* out) {
    if (part.empty() || part.find_first_not_of("0123456789") != std::string::npos) return false;
    try {
      *out = std::stoull(part);
    } catch (const std::exception&) {
      return false;
    }
    return true;
  };
  const size_t colon = text.find(':');
  FrameRange r{0, std::numeric_limits<size_t>::max()};
  const bool ok = colon != std::string::npos && number(text.substr(0, colon), &r.first) &&
                  (colon + 1 == text.size() || number(text.substr(colon + 1), &r.end));
  if (!ok)
    throw UsageError(fmt::format("{} {}: expected A:B, session frames A to B-1 counted from 0 (e.g. 0:500), or A: "
                                 "for A to the end",
                                 flag, text));
  return r;
}

}  // namespace

Action AddRunCommand(CLI::App* app, Logger* log) {
  auto args = std::make_shared<RunArgs>();
  app->add_option("session", args->session, "session folder (TUM RGB-D, ICL-NUIM, Open3D/Redwood or 7-Scenes/3DMatch layout)");
  app->add_option("--config", args->config, "YAML config file layered over the defaults (see configs/default.yaml)");
  app->add_option("--work", args->work, "work directory holding cache/ and runs/")->capture_default_str();
  app->add_option("--set", args->sets, "override one option: stage.key=value (repeatable)");
  app->add_option("--until", args->until, "stop after this stage");
  app->add_option("--frames", args->frames,
                  "A:B: one shard of a long session: the per-frame stages (decode to features_3d, or up to --until) "
                  "on frames A to B-1 only, into the shared cache, where a full run then finds them");
  app->add_option("--pairs", args->pairs,
                  "A:B: one shard of registration: the pairs ending in frames A to B-1 (needs "
                  "registration.prediction=none; each predicted pair depends on the ones before it)");
  app->add_option("--force", args->force, "recompute this stage although cached (repeatable; 'all' = every stage)");
  app->add_option("--threads", args->threads, "threads in all (0 = SLURM_CPUS_PER_TASK if set, else one per core); overrides run.threads");
  app->add_option("--name", args->name, "run name: outputs go to WORK/runs/NAME (default: the session's folder name)");
  app->add_flag("--print-config", args->print_config, "print the effective configuration and exit");
  app->add_flag("-q,--quiet", args->quiet, "only warnings and errors");
  app->add_flag("-v,--verbose", args->verbose, "debug output");
  return [args, log]() {
    PipelineConfig config;
    std::vector<std::string> sets = args->sets;
    if (args->threads >= 0) sets.push_back("run.threads=" + std::to_string(args->threads));
    const ConfigLoader loader = LoadConfig(&config, args->config, sets);
    for (const std::string& w : loader.warnings()) log->Warn("{}", w);
    if (args->print_config) {
      std::fputs(loader.EmitYaml().c_str(), stdout);
      return 0;
    }
    if (args->session.empty()) throw UsageError("run: a SESSION folder is required (see recon run --help)");
    log->SetLevel(args->quiet ? LogLevel::kWarn : args->verbose ? LogLevel::kDebug : ParseLevel(config.run.log_level));
    RunRequest req;
    req.session = args->session;
    req.work_dir = args->work;
    req.name = args->name;
    req.until = args->until;
    if (!args->frames.empty()) req.frames = ParseRange(args->frames, "--frames");
    if (!args->pairs.empty()) req.pairs = ParseRange(args->pairs, "--pairs");
    req.force.insert(args->force.begin(), args->force.end());
    const RunResult result = RunPipeline(req, config, loader, log);
    std::printf("%s\n", (result.run_dir / "run.json").string().c_str());
    return 0;
  };
}

}  // namespace recon
