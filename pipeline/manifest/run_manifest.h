// The run manifest (runs/NAME/run.json, and a failed attempt's runs/NAME.failed/run.failed.json of
// the same shape plus "error") as one typed record: the one place that reads, writes and versions
// it. The pipeline writes it; inspect, report, compare and batch read it.
//
// The typed members are what readers rely on; the open-ended parts (the effective config, the
// session, the metrics, the stages' config sections and each stage's summary) stay JSON.
//
// Versions: kRunManifestFormatVersion is the shape's number. Format 1 is every run.json written so
// far, and its files carry no "format_version" key: a file without one is format 1. A change that
// an older reader would misread bumps the number, and files of a later format name it (ToJson
// writes the key whenever format_version is not 1). Reading is tolerant of older files of format 1:
// a field they lack reads as absent (std::optional, null JSON) or as its default; keys this
// version does not know are ignored.
#pragma once

#include <nlohmann/json.hpp>

#include <cstddef>
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "pipeline/core/error.h"

namespace recon {

inline constexpr int kRunManifestFormatVersion = 1;

// An item a stage could not compute ("failures" of a stage record).
struct StageFailure {
  size_t item = 0;
  std::string label;
  std::string reason;
};

// One stage's record in "stages": what it had to provide, what the cache held, what this run
// computed, its timings and the keys of its results.
struct StageRecord {
  using Failure = StageFailure;
  std::string name;
  int version = 0;
  size_t items = 0;     // items the stage had to provide
  size_t hits = 0;      // found complete and valid in the cache
  size_t computed = 0;  // computed in this run (misses, forced or damaged)
  size_t damaged = 0;   // entries found damaged and recomputed
  size_t forced = 0;    // recomputed because of --force
  size_t failed = 0;    // items that could not be computed
  double seconds = 0;   // wall time of the stage
  double compute_seconds = 0;     // summed over computed items (all threads)
  std::vector<std::string> keys;  // item cache keys (hex), in item order
  std::vector<std::string> labels;
  std::string digest;  // over all item keys: equal digests mean identical stage results
  std::vector<StageFailure> failures;
  nlohmann::json summary = nlohmann::json::object();  // stage-specific figures
};

// A frame the decode stage left out ("skipped_frames").
struct SkippedFrame {
  std::string frame;
  std::string reason;
};

// Why a run failed ("error" of run.failed.json).
struct RunError {
  std::string message;
  int exit_code = 0;
  std::string stage;  // the stage under way ("" in files older than the field)
};

struct RunManifest {
  int format_version = kRunManifestFormatVersion;  // not a key of format-1 files (see above)
  std::string run;                                 // the run's name (its folder's)
  std::string status;                              // "ok" or "failed" ("running" never reaches a file)
  std::string started;                             // UTC, ISO 8601 ("2024-05-01T12:00:00Z"): compares as a time
  double seconds = 0;                              // wall time of the whole run
  int threads = 0;
  std::string until;  // the --until stage; "" for a run through every stage
  std::string recon_version;
  std::string work_dir;  // the absolute work directory ("" in older files)
  size_t damaged_entries = 0;
  std::optional<size_t> frames_used;  // absent when the run failed before decoding finished
  std::vector<StageRecord> stages;    // in the order they ran
  // Output name -> file in the run folder (ordered by name, as in the file). Written when not empty:
  // a run that failed before its first output has none.
  std::map<std::string, std::string> outputs;
  std::optional<std::vector<SkippedFrame>> skipped_frames;  // absent with frames_used
  std::optional<RunError> error;                            // failed attempts only
  // Open-ended parts, kept as written; null: absent (each is an object when present).
  nlohmann::json config;            // the effective configuration
  nlohmann::json session;           // the session read (path, format, frames, intrinsics, ...)
  nlohmann::json metrics;           // the trajectory against ground truth (when there is one)
  nlohmann::json metrics_odometry;  // the same for the odometry-only trajectory
  nlohmann::json metrics_pose_graph;  // and for the pose graph's alone (when bundle adjustment ran)
  nlohmann::json mono;              // a monocular run: tracked frames, keyframes, landmarks, loops
  nlohmann::json localize;          // a recon localize run: the map, placements, frames localised
  nlohmann::json stage_sections;    // stage -> the config sections in its cache keys
  nlohmann::json shard;             // a shard's run only: {"frames": [A, B]} or {"pairs": [A, B]}

  // The first record of stage `name`, or nullptr.
  const StageRecord* Stage(const std::string& name) const;
};

// A manifest file whose text is not a JSON object. what() is "FILE: not a valid run manifest
// (JSON)"; parse_error() is the JSON parser's message ("" when the text is JSON but not an object),
// for readers that word the error their own way.
class ManifestSyntaxError : public InputError {
 public:
  ManifestSyntaxError(const std::string& source, std::string parse_error);
  const std::string& parse_error() const { return parse_error_; }

 private:
  std::string parse_error_;
};

// The manifest as run.json holds it. For every manifest the pipeline writes,
// ToJson(RunManifestFromJson(j, ...)).dump(1) == j.dump(1).
nlohmann::json ToJson(const RunManifest& manifest);
nlohmann::json StageRecordToJson(const StageRecord& stage);

// The typed manifest of a JSON document. Throws ManifestSyntaxError when `j` is not an object and
// InputError naming `source` (the file) and the key (e.g. "stages[2].items") when a field that is
// present has the wrong type. Absent fields are not an error.
RunManifest RunManifestFromJson(const nlohmann::json& j, const std::string& source);

// A manifest file as read: its JSON document, for readers that show the open-ended parts as
// written, and the same typed.
struct ManifestFile {
  std::filesystem::path path;
  nlohmann::json json;
  RunManifest manifest;
};

// Reads a manifest file (run.json or run.failed.json). Throws InputError naming the file when it
// is missing or unreadable, ManifestSyntaxError when it is not a JSON object, and InputError naming
// the file and the key when a field has the wrong type.
ManifestFile ReadManifestFile(const std::filesystem::path& file);

// RUN_DIR/run.json, typed; throws as ReadManifestFile.
RunManifest ReadRunManifest(const std::filesystem::path& run_dir);

// For tolerant readers: the manifest in `file`, or std::nullopt when it is missing, unreadable, not
// a JSON object or has a field of the wrong type.
std::optional<RunManifest> TryReadManifest(const std::filesystem::path& file);

// Writes RUN_DIR/run.json atomically (the folder is created). Throws IoError.
void WriteRunManifest(const std::filesystem::path& run_dir, const RunManifest& manifest);
// Writes a failed attempt's DIR/run.failed.json atomically (the folder is created). Throws IoError.
void WriteFailedRunManifest(const std::filesystem::path& dir, const RunManifest& manifest);

}  // namespace recon
