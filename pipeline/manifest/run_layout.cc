#include "pipeline/manifest/run_layout.h"

#include "pipeline/manifest/run_manifest.h"

#include <string>
#include <system_error>

namespace recon {

namespace fs = std::filesystem;

namespace {

// run.json's "started" (ISO 8601, so that strings compare as times), or empty.
std::string StartedOf(const fs::path& manifest) {
  const std::optional<RunManifest> m = TryReadManifest(manifest);
  return m ? m->started : "";
}

}  // namespace

fs::path FailedRunDir(const fs::path& run_dir) {
  fs::path dir = run_dir;
  if (dir.filename().empty()) dir = dir.parent_path();  // "runs/NAME/"
  return dir.string() + kFailedRunSuffix;
}

bool IsFailedRunDir(const fs::path& dir) {
  std::error_code ec;
  return fs::is_regular_file(dir / kFailedManifestName, ec) && !fs::exists(dir / kRunManifestName, ec);
}

std::optional<fs::path> LatestFailure(const fs::path& run_dir) {
  std::error_code ec;
  const fs::path beside = FailedRunDir(run_dir) / kFailedManifestName;
  if (fs::is_regular_file(beside, ec)) return beside;
  const fs::path inside = run_dir / kFailedManifestName;
  if (fs::is_regular_file(inside, ec) && StartedOf(inside) > StartedOf(run_dir / kRunManifestName)) return inside;
  return std::nullopt;
}

}  // namespace recon
