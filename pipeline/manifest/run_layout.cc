#include "pipeline/manifest/run_layout.h"

#include <system_error>

namespace recon {

namespace fs = std::filesystem;

fs::path FailedRunDir(const fs::path& run_dir) {
  fs::path dir = run_dir;
  if (dir.filename().empty()) dir = dir.parent_path();  // "runs/NAME/"
  return dir.string() + kFailedRunSuffix;
}

bool IsFailedRunDir(const fs::path& dir) {
  std::error_code ec;
  return fs::is_regular_file(dir / kFailedManifestName, ec) && !fs::exists(dir / kRunManifestName, ec);
}

}  // namespace recon
