// recon: offline batch RGB-D(+IMU) reconstruction. Exit codes: 0 ok, 1 internal error, 2 usage or
// config error, 3 bad input data, 4 I/O error.
#include <CLI/CLI.hpp>
#include <dlfcn.h>
#include <malloc.h>

#include <exception>
#include <map>
#include <string>

#include "pipeline/cli/commands.h"
#include "pipeline/core/error.h"
#include "pipeline/core/log.h"
#include "pipeline/core/version.h"

int main(int argc, char** argv) {
  // Frame-sized buffers (1-3 MB: images, cache files, EXR bytes) are allocated and freed for every
  // item. glibc serves such sizes with a fresh mmap each time, so every use faults its pages in again
  // and every free unmaps them; in this VM that was a third of a run's wall time (fr3/teddy, median of
  // 3 interleaved runs: 22.4 s -> 15.1 s, system time 4.8 s -> 1.2 s, peak RSS +1.5%). Keeping them
  // in the heap (below 64 MB) and not trimming it (below 256 MB of free top) reuses the pages.
  mallopt(M_MMAP_THRESHOLD, 64 << 20);
  mallopt(M_TRIM_THRESHOLD, 256 << 20);
  // Debian's libblas.so.3 / liblapack.so.3 may be OpenBLAS (pthreads), which starts a worker thread
  // per extra core when it is loaded; each busy-waits (sched_yield) for ~2^28 cycles before sleeping,
  // and again after every threaded call. Our BLAS work (SuiteSparse / Ceres on pose graphs of a few
  // hundred poses) is small and the stages already use every core, so BLAS runs single-threaded and
  // its server is stopped here: on a warm re-run of fr3/teddy the spinning thread took ~0.1 s of one of
  // the two cores. Other BLAS implementations do not have these symbols; nothing happens then.
  if (auto set_threads = reinterpret_cast<void (*)(int)>(dlsym(RTLD_DEFAULT, "openblas_set_num_threads")))
    set_threads(1);
  if (auto shutdown = reinterpret_cast<int (*)()>(dlsym(RTLD_DEFAULT, "blas_thread_shutdown_"))) shutdown();
  recon::Logger log;
  CLI::App app{"recon: offline batch RGB-D(+IMU) reconstruction with a content-addressed stage cache.\n"
               "Exit codes: 0 success, 1 internal error, 2 usage/config error, 3 bad input data, 4 I/O error."};
  app.set_version_flag("--version", std::string("recon ") + recon::kReconVersion);
  app.require_subcommand(1);
  std::map<CLI::App*, recon::Action> actions;
  auto add = [&](const char* name, const char* help, recon::Action (*fn)(CLI::App*, recon::Logger*)) {
    CLI::App* sub = app.add_subcommand(name, help);
    actions[sub] = fn(sub, &log);
  };
  add("run", "Run the pipeline on a session folder (cached per stage and item).", recon::AddRunCommand);
  add("localize", "Place a session in a saved run's map (localisation; the map is not changed).",
      recon::AddLocalizeCommand);
  add("eval", "Evaluate a TUM trajectory against ground truth (ATE, RPE).", recon::AddEvalCommand);
  add("synth", "Generate a synthetic RGB-D + IMU session with exact ground truth.", recon::AddSynthCommand);
  add("inspect", "Show what a work directory's cache and runs hold.", recon::AddInspectCommand);
  add("compare", "Compare two runs stage by stage: the first difference and why, and what each stage produced.",
      recon::AddCompareCommand);
  add("batch", "Run every session under a folder (N at a time, one shared cache) and summarise.",
      recon::AddBatchCommand);
  add("gc", "Remove the cache entries no kept run references (safe while other runs use the cache).",
      recon::AddGcCommand);
  add("report", "Write a self-contained HTML report of a run (plots, 3D mesh view).", recon::AddReportCommand);
  add("overlay", "Draw a frame's depth over its colour image, before and after registration (check a calibration).",
      recon::AddOverlayCommand);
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
