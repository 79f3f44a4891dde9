#include <CLI/CLI.hpp>

#include <fmt/format.h>

#include <cstdio>

#include "pipeline/cli/commands.h"
#include "pipeline/core/error.h"
#include "pipeline/core/log.h"
#include "pipeline/run/pipeline.h"
#include "pipeline/run/saved_map.h"
#include "pipeline/run/stage_table.h"

namespace recon {

Action AddLocalizeCommand(CLI::App* app, Logger* log) {
  struct Args {
    std::string map_run, session, config, work = "recon_work", name;
    std::vector<std::string> sets;
    int threads = -1;
    bool quiet = false;
  };
  auto a = std::make_shared<Args>();
  app->add_option("map_run", a->map_run, "a complete RGB-D run whose map the session is placed in (WORK/runs/NAME)")
      ->required();
  app->add_option("session", a->session, "the new session folder")->required();
  app->add_option("--config", a->config, "YAML config file layered over the defaults");
  app->add_option("--work", a->work, "work directory holding cache/ and runs/")->capture_default_str();
  app->add_option("--set", a->sets, "override one option: stage.key=value (repeatable)");
  app->add_option("--threads", a->threads, "threads in all (0 = one per core)");
  app->add_option("--name", a->name, "run name: outputs go to WORK/runs/NAME (default: SESSION.in.MAP)");
  app->add_flag("-q,--quiet", a->quiet, "only warnings and errors");
  return [a, log]() {
    PipelineConfig config;
    std::vector<std::string> sets = a->sets;
    if (a->threads >= 0) sets.push_back("run.threads=" + std::to_string(a->threads));
    const ConfigLoader loader = LoadConfig(&config, a->config, sets);
    for (const std::string& w : loader.warnings()) log->Warn("{}", w);
    if (a->quiet) log->SetLevel(LogLevel::kWarn);
    // The map first: a bad MAP_RUN is an error before anything is computed.
    auto map = std::make_shared<const SavedMap>(LoadSavedMap(a->map_run));
    log->Info("map: run {} ({} keyframes)", map->run, map->frames.size());
    RunRequest req;
    req.session = a->session;
    req.work_dir = a->work;
    req.name = !a->name.empty() ? a->name
                                 : std::filesystem::path(a->session).lexically_normal().filename().string() + ".in." +
                                       map->run;
    const RunResult result = RunPipeline(req, config, loader, log, LocalizeStages(map));
    const nlohmann::json& l = result.manifest["localize"];
    std::printf("localised: %zu of %zu frames\n", l.value("localised_frames", size_t{0}), l.value("frames", size_t{0}));
    if (l.value("localised", false))
      std::printf("placed by the map: %zu frames (the others tracked from them); first at %.2f s into the session\n",
                  l.value("agreeing_frames", size_t{0}), l.value("first_localisation_s", 0.0));
    std::printf("%s\n", (result.run_dir / "run.json").string().c_str());
    return 0;
  };
}

}  // namespace recon
