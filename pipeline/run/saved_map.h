// Reads a saved run as a map to localise against (stages/localize).
#pragma once

#include <filesystem>

#include "stages/localize/localize.h"

namespace recon {

// Reads MAP_RUN (WORK/runs/NAME): a complete RGB-D run (status ok) with its pose graph, final
// trajectory, and the keyframes' features and vocabulary in its cache. Throws InputError naming the
// file for anything missing or not so (a failed or monocular run, a cache removed by recon gc).
SavedMap LoadSavedMap(const std::filesystem::path& run_dir);

}  // namespace recon
