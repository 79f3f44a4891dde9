#include <CLI/CLI.hpp>
#include <fmt/format.h>

#include <chrono>
#include <cstdio>
#include <filesystem>

#include "pipeline/cli/commands.h"
#include "pipeline/config/config.h"
#include "pipeline/core/error.h"
#include "pipeline/core/fs.h"
#include "pipeline/core/log.h"
#include "pipeline/core/text.h"
#include "pipeline/synth/synth.h"

namespace recon {
namespace {

namespace fs = std::filesystem;

// "START:DURATION" in seconds.
std::pair<double, double> ParseInterval(const std::string& text, const char* flag) {
  const size_t colon = text.find(':');
  double a = 0, b = 0;
  if (colon == std::string::npos || !ParseDouble(text.substr(0, colon), &a) ||
      !ParseDouble(text.substr(colon + 1), &b) || a < 0 || b <= 0)
    throw UsageError(fmt::format("{} {}: expected START:DURATION in seconds, e.g. 2.0:1.0", flag, text));
  return {a, b};
}

}  // namespace

Action AddSynthCommand(CLI::App* app, Logger* log) {
  struct Args {
    std::string out;
    std::string config;
    int frames = -1;
    long long seed = -1;
    std::string blackout, drop;
    std::vector<std::string> sets;
    bool overwrite = false;
    bool print_config = false;
  };
  auto a = std::make_shared<Args>();
  app->add_option("out", a->out, "output session folder (TUM layout + imu.csv + session.yaml)");
  app->add_option("--frames", a->frames, "number of frames (default 600: one 20 s loop)");
  app->add_option("--seed", a->seed, "random seed: scene, trajectory phases and noise (default 1)");
  app->add_option("--blackout", a->blackout, "black out vision for START:DURATION seconds (IMU goes on)");
  app->add_option("--drop", a->drop, "drop the frames of START:DURATION seconds");
  app->add_option("--config", a->config, "YAML file with a synth: section");
  app->add_option("--set", a->sets, "override one generator option: synth.key=value (repeatable)");
  app->add_flag("--overwrite", a->overwrite, "replace OUT if it exists");
  app->add_flag("--print-config", a->print_config, "print the generator options and exit");
  return [a, log]() {
    synth::SynthOptions opts;
    ConfigLoader loader({MakeSection("synth", "Synthetic session generator (recon synth).", &opts)});
    if (!a->config.empty()) loader.ApplyFile(a->config);
    std::vector<std::string> sets = a->sets;
    if (a->frames >= 0) sets.push_back(fmt::format("synth.frames={}", a->frames));
    if (a->seed >= 0) sets.push_back(fmt::format("synth.seed={}", a->seed));
    if (!a->blackout.empty()) {
      const auto [s, d] = ParseInterval(a->blackout, "--blackout");
      sets.push_back(fmt::format("synth.blackout_start={}", s));
      sets.push_back(fmt::format("synth.blackout_duration={}", d));
    }
    if (!a->drop.empty()) {
      const auto [s, d] = ParseInterval(a->drop, "--drop");
      sets.push_back(fmt::format("synth.drop_start={}", s));
      sets.push_back(fmt::format("synth.drop_duration={}", d));
    }
    for (const std::string& s : sets) loader.ApplySet(s);
    loader.CheckAll();
    for (const std::string& w : loader.warnings()) log->Warn("{}", w);
    if (a->print_config) {
      std::fputs(loader.EmitYaml().c_str(), stdout);
      return 0;
    }
    if (a->out.empty()) throw UsageError("synth: an OUT folder is required (see recon synth --help)");
    const fs::path out = fs::absolute(a->out).lexically_normal();
    std::error_code ec;
    if (fs::exists(out, ec) && !a->overwrite)
      throw UsageError(out.string() + ": already exists (use --overwrite to replace it)");
    // Generate beside the destination and rename: an interrupted run leaves no half-written session.
    const fs::path tmp = out.parent_path() / UniqueTempName("." + out.filename().string());
    CreateDirectories(tmp);
    const auto t0 = std::chrono::steady_clock::now();
    synth::SynthSummary summary;
    try {
      summary = synth::GenerateSession(opts, tmp, [&](int done, int total) {
        if (log->IsTerminal()) log->Status(fmt::format("  synth {}/{}", done, total));
      });
    } catch (...) {
      fs::remove_all(tmp, ec);
      throw;
    }
    log->Status("");
    if (fs::exists(out, ec)) fs::remove_all(out, ec);
    fs::rename(tmp, out, ec);
    if (ec) throw IoError(fmt::format("{}: cannot move the generated session into place: {}", out.string(), ec.message()));
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    log->Info("wrote {} frames ({} dropped, {} blacked out), {} IMU samples, {:.1f} s of motion in {:.1f} s ({:.1f} "
              "frames/s)",
              summary.frames_written, summary.frames_dropped, summary.frames_blacked_out, summary.imu_samples,
              summary.duration_s, seconds, summary.frames_written / std::max(seconds, 1e-9));
    std::printf("%s\n", out.string().c_str());
    return 0;
  };
}

}  // namespace recon
