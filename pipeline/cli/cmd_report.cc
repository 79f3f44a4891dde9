#include <CLI/CLI.hpp>

#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>

#include "pipeline/cli/commands.h"
#include "pipeline/core/error.h"
#include "pipeline/report/report.h"

namespace recon {

Action AddReportCommand(CLI::App* app, Logger*) {
  struct Args {
    std::string run, out, assets;
    bool no_mesh = false;
  };
  auto a = std::make_shared<Args>();
  app->add_option("run", a->run, "run folder (WORK/runs/NAME, written by `recon run`)")->required();
  app->add_option("--out", a->out, "HTML file to write (default: RUN/report.html)");
  app->add_flag("--no-mesh", a->no_mesh, "do not embed the mesh (smaller page, no 3D view)");
  app->add_option("--assets", a->assets,
                  "viewer assets folder with viewer.js and node_modules/three (default: $RECON_REPORT_ASSETS, "
                  "else pipeline/report/web of the source tree; install with scripts/install-node-tools)");
  return [a]() {
    const std::filesystem::path run_dir = a->run;
    if (!std::filesystem::is_directory(run_dir)) throw InputError(a->run + ": not a folder (expected WORK/runs/NAME)");
    ReportOptions options;
    options.assets_dir = a->assets.empty() ? DefaultReportAssetsDir() : std::filesystem::path(a->assets);
    options.embed_mesh = !a->no_mesh;
    const std::filesystem::path out = a->out.empty() ? run_dir / "report.html" : std::filesystem::path(a->out);
    const size_t bytes = WriteReport(run_dir, out, options);
    std::printf("%s (%.1f MB)\n", out.string().c_str(), static_cast<double>(bytes) / 1e6);
    return 0;
  };
}

}  // namespace recon
