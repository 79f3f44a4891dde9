#include "pipeline/manifest/run_manifest.h"

#include <fmt/format.h>

#include <climits>
#include <cstdint>
#include <utility>

#include "pipeline/core/fs.h"
#include "pipeline/manifest/run_layout.h"

namespace recon {
namespace {

using nlohmann::json;

// Where a value sits: the file and the key's path in it ("stages[2].items").
struct Where {
  const std::string& source;
  std::string key;

  Where Member(const std::string& name) const { return {source, key.empty() ? name : key + "." + name}; }
  Where Element(size_t i) const { return {source, fmt::format("{}[{}]", key, i)}; }
};

// A wrong value as the message shows it: scalars as written, structures by their kind.
std::string Shown(const json& v) {
  if (v.is_object()) return "an object";
  if (v.is_array()) return "an array";
  std::string s = v.dump();
  if (s.size() > 40) s = s.substr(0, 37) + "...";
  return s;
}

[[noreturn]] void Wrong(const Where& w, const json& v, const char* expected) {
  throw InputError(fmt::format("{}: {}: expected {}, found {}", w.source, w.key, expected, Shown(v)));
}

std::string AsString(const json& v, const Where& w) {
  if (!v.is_string()) Wrong(w, v, "a string");
  return v.get<std::string>();
}

int AsInt(const json& v, const Where& w) {
  if (v.is_number_unsigned() && v.get<std::uint64_t>() <= static_cast<std::uint64_t>(INT_MAX))
    return static_cast<int>(v.get<std::uint64_t>());
  if (v.is_number_integer() && !v.is_number_unsigned() && v.get<std::int64_t>() >= INT_MIN &&
      v.get<std::int64_t>() <= INT_MAX)
    return static_cast<int>(v.get<std::int64_t>());
  Wrong(w, v, "an integer");
}

size_t AsCount(const json& v, const Where& w) {
  if (v.is_number_unsigned()) return v.get<size_t>();
  // A parsed file holds non-negative integers as unsigned; a JSON built in memory from an int does not.
  if (v.is_number_integer() && v.get<std::int64_t>() >= 0) return static_cast<size_t>(v.get<std::int64_t>());
  Wrong(w, v, "a non-negative integer");
}

double AsNumber(const json& v, const Where& w) {
  if (!v.is_number()) Wrong(w, v, "a number");
  return v.get<double>();
}

json AsObject(const json& v, const Where& w) {
  if (!v.is_object()) Wrong(w, v, "an object");
  return v;
}

const json& AsArray(const json& v, const Where& w) {
  if (!v.is_array()) Wrong(w, v, "an array");
  return v;
}

std::vector<std::string> AsStrings(const json& v, const Where& w) {
  std::vector<std::string> out;
  for (size_t i = 0; i < AsArray(v, w).size(); ++i) out.push_back(AsString(v[i], w.Element(i)));
  return out;
}

// The members of one object of the manifest. Get(key, out, as) sets *out from a present member
// (checked by `as`) and leaves it as it is when the member is absent.
class Fields {
 public:
  Fields(const json& object, const Where& where) : object_(object), where_(where) {
    if (!object_.is_object()) Wrong(where_, object_, "an object");
  }

  template <class T, class As>
  bool Get(const char* key, T* out, As as) const {
    const auto it = object_.find(key);
    if (it == object_.end()) return false;
    *out = as(*it, where_.Member(key));
    return true;
  }

  // Calls read(element, where) for each element of the array `key`, when it is present.
  template <class Read>
  bool Each(const char* key, Read read) const {
    const auto it = object_.find(key);
    if (it == object_.end()) return false;
    const Where w = where_.Member(key);
    for (size_t i = 0; i < AsArray(*it, w).size(); ++i) read((*it)[i], w.Element(i));
    return true;
  }

 private:
  const json& object_;
  const Where& where_;
};

StageFailure StageFailureFromJson(const json& j, const Where& w) {
  const Fields f(j, w);
  StageFailure out;
  f.Get("item", &out.item, AsCount);
  f.Get("label", &out.label, AsString);
  f.Get("reason", &out.reason, AsString);
  return out;
}

StageRecord StageRecordFromJson(const json& j, const Where& w) {
  const Fields f(j, w);
  StageRecord s;
  f.Get("name", &s.name, AsString);
  f.Get("version", &s.version, AsInt);
  f.Get("items", &s.items, AsCount);
  f.Get("hits", &s.hits, AsCount);
  f.Get("computed", &s.computed, AsCount);
  f.Get("damaged", &s.damaged, AsCount);
  f.Get("forced", &s.forced, AsCount);
  f.Get("failed", &s.failed, AsCount);
  f.Get("seconds", &s.seconds, AsNumber);
  f.Get("compute_seconds", &s.compute_seconds, AsNumber);
  f.Get("keys", &s.keys, AsStrings);
  f.Get("labels", &s.labels, AsStrings);
  f.Get("digest", &s.digest, AsString);
  f.Each("failures", [&](const json& e, const Where& at) { s.failures.push_back(StageFailureFromJson(e, at)); });
  f.Get("summary", &s.summary, [](const json& v, const Where&) { return v; });  // open-ended, any JSON
  return s;
}

std::string ManifestText(const RunManifest& m) { return ToJson(m).dump(1) + "\n"; }

}  // namespace

const StageRecord* RunManifest::Stage(const std::string& name) const {
  for (const StageRecord& s : stages)
    if (s.name == name) return &s;
  return nullptr;
}

ManifestSyntaxError::ManifestSyntaxError(const std::string& source, std::string parse_error)
    : InputError(source + ": not a valid run manifest (JSON)"), parse_error_(std::move(parse_error)) {}

json StageRecordToJson(const StageRecord& s) {
  json failures = json::array();
  for (const StageFailure& f : s.failures)
    failures.push_back({{"item", f.item}, {"label", f.label}, {"reason", f.reason}});
  return {{"name", s.name},         {"version", s.version},
          {"items", s.items},       {"hits", s.hits},
          {"computed", s.computed}, {"damaged", s.damaged},
          {"forced", s.forced},     {"failed", s.failed},
          {"seconds", s.seconds},   {"compute_seconds", s.compute_seconds},
          {"digest", s.digest},     {"keys", s.keys},
          {"labels", s.labels},     {"failures", std::move(failures)},
          {"summary", s.summary}};
}

json ToJson(const RunManifest& m) {
  json j = {{"recon_version", m.recon_version},
            {"run", m.run},
            {"started", m.started},
            {"status", m.status},
            {"seconds", m.seconds},
            {"threads", m.threads},
            {"until", m.until},
            {"work_dir", m.work_dir},
            {"damaged_entries", m.damaged_entries}};
  if (m.format_version != 1) j["format_version"] = m.format_version;  // format 1 is implicit
  j["stages"] = json::array();
  for (const StageRecord& s : m.stages) j["stages"].push_back(StageRecordToJson(s));
  if (m.frames_used) j["frames_used"] = *m.frames_used;
  if (m.skipped_frames) {
    j["skipped_frames"] = json::array();
    for (const SkippedFrame& f : *m.skipped_frames)
      j["skipped_frames"].push_back({{"frame", f.frame}, {"reason", f.reason}});
  }
  if (!m.outputs.empty()) j["outputs"] = m.outputs;
  if (m.error)
    j["error"] = {{"message", m.error->message}, {"exit_code", m.error->exit_code}, {"stage", m.error->stage}};
  const std::pair<const char*, const json*> open_ended[] = {{"config", &m.config},
                                                            {"session", &m.session},
                                                            {"metrics", &m.metrics},
                                                            {"metrics_odometry", &m.metrics_odometry},
                                                            {"metrics_pose_graph", &m.metrics_pose_graph},
                                                            {"mono", &m.mono},
                                                            {"localize", &m.localize},
                                                            {"stage_sections", &m.stage_sections},
                                                            {"shard", &m.shard}};
  for (const auto& [key, value] : open_ended)
    if (!value->is_null()) j[key] = *value;
  return j;
}

RunManifest RunManifestFromJson(const json& j, const std::string& source) {
  if (!j.is_object()) throw ManifestSyntaxError(source, "");
  const Where top{source, ""};
  const Fields f(j, top);
  RunManifest m;
  if (f.Get("format_version", &m.format_version, AsInt) && m.format_version < 1)
    Wrong(top.Member("format_version"), j["format_version"], "a format number >= 1");
  f.Get("run", &m.run, AsString);
  f.Get("status", &m.status, AsString);
  f.Get("started", &m.started, AsString);
  f.Get("seconds", &m.seconds, AsNumber);
  f.Get("threads", &m.threads, AsInt);
  f.Get("until", &m.until, AsString);
  f.Get("recon_version", &m.recon_version, AsString);
  f.Get("work_dir", &m.work_dir, AsString);
  f.Get("damaged_entries", &m.damaged_entries, AsCount);
  size_t frames_used = 0;
  if (f.Get("frames_used", &frames_used, AsCount)) m.frames_used = frames_used;
  f.Each("stages", [&](const json& e, const Where& at) { m.stages.push_back(StageRecordFromJson(e, at)); });
  std::vector<SkippedFrame> skipped;
  if (f.Each("skipped_frames", [&](const json& e, const Where& at) {
        const Fields frame(e, at);
        SkippedFrame s;
        frame.Get("frame", &s.frame, AsString);
        frame.Get("reason", &s.reason, AsString);
        skipped.push_back(std::move(s));
      }))
    m.skipped_frames = std::move(skipped);
  json outputs;
  if (f.Get("outputs", &outputs, AsObject))
    for (const auto& [name, file] : outputs.items())
      m.outputs[name] = AsString(file, top.Member("outputs").Member(name));
  json error;
  if (f.Get("error", &error, AsObject)) {
    const Where at = top.Member("error");
    const Fields e(error, at);
    RunError r;
    e.Get("message", &r.message, AsString);
    e.Get("exit_code", &r.exit_code, AsInt);
    e.Get("stage", &r.stage, AsString);
    m.error = std::move(r);
  }
  f.Get("config", &m.config, AsObject);
  f.Get("session", &m.session, AsObject);
  f.Get("metrics", &m.metrics, AsObject);
  f.Get("metrics_odometry", &m.metrics_odometry, AsObject);
  f.Get("metrics_pose_graph", &m.metrics_pose_graph, AsObject);
  f.Get("mono", &m.mono, AsObject);
  f.Get("localize", &m.localize, AsObject);
  f.Get("stage_sections", &m.stage_sections, AsObject);
  f.Get("shard", &m.shard, AsObject);
  return m;
}

ManifestFile ReadManifestFile(const std::filesystem::path& file) {
  ManifestFile out;
  out.path = file;
  const std::string text = ReadInputFile(file);
  try {
    out.json = json::parse(text);
  } catch (const json::exception& e) {  // a syntax error, or a number out of range
    throw ManifestSyntaxError(file.string(), e.what());
  }
  out.manifest = RunManifestFromJson(out.json, file.string());
  return out;
}

RunManifest ReadRunManifest(const std::filesystem::path& run_dir) {
  return ReadManifestFile(run_dir / kRunManifestName).manifest;
}

std::optional<RunManifest> TryReadManifest(const std::filesystem::path& file) {
  const std::optional<std::string> text = TryReadFile(file);
  if (!text) return std::nullopt;
  const json j = json::parse(*text, nullptr, false);
  if (j.is_discarded()) return std::nullopt;
  try {
    return RunManifestFromJson(j, file.string());
  } catch (const InputError&) {
    return std::nullopt;
  }
}

void WriteRunManifest(const std::filesystem::path& run_dir, const RunManifest& manifest) {
  CreateDirectories(run_dir);
  WriteFileAtomic(run_dir / kRunManifestName, ManifestText(manifest));
}

void WriteFailedRunManifest(const std::filesystem::path& dir, const RunManifest& manifest) {
  CreateDirectories(dir);
  WriteFileAtomic(dir / kFailedManifestName, ManifestText(manifest));
}

}  // namespace recon
