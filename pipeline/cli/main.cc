// recon: offline batch RGB-D(+IMU) reconstruction. Exit codes: 0 ok, 1 internal error, 2 usage or
// config error, 3 bad input data, 4 I/O error.
#include <CLI/CLI.hpp>

#include <exception>
#include <map>

#include "pipeline/cli/commands.h"
#include "pipeline/core/error.h"
#include "pipeline/core/log.h"

int main(int argc, char** argv) {
  recon::Logger log;
  CLI::App app{"recon: offline batch RGB-D(+IMU) reconstruction with a content-addressed stage cache.\n"
               "Exit codes: 0 success, 1 internal error, 2 usage/config error, 3 bad input data, 4 I/O error."};
  app.set_version_flag("--version", "recon 0.1.0");
  app.require_subcommand(1);
  std::map<CLI::App*, recon::Action> actions;
  auto add = [&](const char* name, const char* help, recon::Action (*fn)(CLI::App*, recon::Logger*)) {
    CLI::App* sub = app.add_subcommand(name, help);
    actions[sub] = fn(sub, &log);
  };
  add("run", "Run the pipeline on a session folder (cached per stage and item).", recon::AddRunCommand);
  add("eval", "Evaluate a TUM trajectory against ground truth (ATE, RPE).", recon::AddEvalCommand);
  add("synth", "Generate a synthetic RGB-D + IMU session with exact ground truth.", recon::AddSynthCommand);
  add("inspect", "Show what a work directory's cache and runs hold.", recon::AddInspectCommand);
  add("compare", "Compare two runs stage by stage: the first difference and why, and what each stage produced.",
      recon::AddCompareCommand);
  add("batch", "Run every session under a folder (N at a time, one shared cache) and summarise.",
      recon::AddBatchCommand);
  add("report", "Write a self-contained HTML report of a run (plots, 3D mesh view).", recon::AddReportCommand);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? 0 : static_cast<int>(recon::ExitCode::kUsage);
  }
  try {
    for (CLI::App* sub : app.get_subcommands()) return actions.at(sub)();
  } catch (const recon::Error& e) {
    log.Error("{}", e.what());
    return static_cast<int>(e.code());
  } catch (const std::exception& e) {
    log.Error("internal error: {}", e.what());
    return static_cast<int>(recon::ExitCode::kInternal);
  }
  return 0;
}
