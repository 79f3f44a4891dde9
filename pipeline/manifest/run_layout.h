// Where a work directory keeps its runs' manifests, as far as readers of them need to know:
//   WORK/runs/NAME/run.json                 the last complete run
//   WORK/runs/NAME.failed/run.failed.json   the last attempt, when it failed after NAME was published
//   WORK/runs/NAME.prev/                    the run NAME replaced, while a publish is under way
// How these folders are staged and published is the run layer's (pipeline/run/run_folder.h).
#pragma once

#include <filesystem>
#include <optional>

namespace recon {

// A complete run's manifest inside runs/NAME.
inline constexpr const char* kRunManifestName = "run.json";
// The suffix of a failed attempt's folder (runs/NAME.failed).
inline constexpr const char* kFailedRunSuffix = ".failed";
// The suffix of the replaced run while a publish is under way (runs/NAME.prev).
inline constexpr const char* kPreviousRunSuffix = ".prev";
// The failed attempt's manifest inside runs/NAME.failed.
inline constexpr const char* kFailedManifestName = "run.failed.json";

// runs/NAME.failed beside a run folder runs/NAME.
std::filesystem::path FailedRunDir(const std::filesystem::path& run_dir);

// True when `dir` is a failed attempt's folder (it holds run.failed.json and no run.json).
bool IsFailedRunDir(const std::filesystem::path& dir);

// The manifest of the latest attempt of the run in `run_dir` when that attempt failed after the
// run was published: runs/NAME.failed/run.failed.json, or (folders written before run folders were
// published atomically) a run.failed.json inside runs/NAME started later than its run.json.
std::optional<std::filesystem::path> LatestFailure(const std::filesystem::path& run_dir);

}  // namespace recon
