#include "pipeline/cache/cache.h"

#include <fmt/format.h>

#include <fcntl.h>
#include <sys/stat.h>

#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>

#include "pipeline/cache/lease.h"
#include "pipeline/core/error.h"
#include "pipeline/core/fs.h"

namespace recon {
namespace {

constexpr uint64_t kMapFileBytes = uint64_t{4} << 20;  // 4 MiB: larger cache files are mapped, not read

constexpr const char* kManifestName = "manifest.json";
constexpr const char* kFormat = "recon-cache-entry";
constexpr int kFormatVersion = 1;

// True when every field Lookup and CacheEntry read has the type EntryWriter writes: json::value()
// throws for another ("format": 1), and a float too large for the integer asked for is undefined.
bool HasOurFieldTypes(const nlohmann::json& m) {
  using json = nlohmann::json;
  const auto absent_or = [](const json& j, const char* key, bool (json::*is_type)() const noexcept) {
    const auto it = j.find(key);
    return it == j.end() || ((*it).*is_type)();
  };
  if (!absent_or(m, "format", &json::is_string) || !absent_or(m, "format_version", &json::is_number_integer) ||
      !absent_or(m, "key", &json::is_string) || !absent_or(m, "stage", &json::is_string) || !m.contains("meta") ||
      !m["meta"].is_object())
    return false;
  if (m.contains("files") && m["files"].is_array())
    for (const json& f : m["files"])
      if (!f.is_object() || !absent_or(f, "name", &json::is_string) ||
          !absent_or(f, "size", &json::is_number_unsigned) || !absent_or(f, "xxh3_128", &json::is_string))
        return false;
  return true;
}

}  // namespace

KeyBuilder::KeyBuilder(std::string_view stage, int version)
    : hasher_(std::make_unique<Hasher>()), ingredients_(nlohmann::json::object()) {
  hasher_->Field("recon-key/1").Field(stage).Field(std::to_string(version));
  ingredients_["stage"] = std::string(stage);
  ingredients_["stage_version"] = version;
}

KeyBuilder& KeyBuilder::Options(std::string_view canonical) {
  hasher_->Field("options").Field(canonical);
  ingredients_["options"] = std::string(canonical);
  return *this;
}

KeyBuilder& KeyBuilder::Input(std::string_view name, const Digest& digest) {
  const std::string hex = digest.Hex();
  hasher_->Field("input").Field(name).Field(hex);
  ingredients_["inputs"][std::string(name)] = hex;
  return *this;
}

KeyBuilder& KeyBuilder::Value(std::string_view name, std::string_view value) {
  hasher_->Field("value").Field(name).Field(value);
  ingredients_["values"][std::string(name)] = std::string(value);
  return *this;
}

Digest KeyBuilder::Finish() const { return hasher_->Finish(); }

StageKey MakeKey(const KeyBuilder& builder) { return StageKey{builder.Finish(), builder.Ingredients()}; }

CacheEntry::CacheEntry(std::filesystem::path dir, nlohmann::json manifest, std::map<std::string, Contents> files)
    : dir_(std::move(dir)), manifest_(std::move(manifest)) {
  for (auto& kv : files) files_.emplace(kv.first, std::move(kv.second));
}

bool CacheEntry::Has(std::string_view name) const { return files_.find(name) != files_.end(); }

std::string_view CacheEntry::File(std::string_view name) const {
  const auto it = files_.find(name);
  if (it == files_.end()) throw std::out_of_range(fmt::format("cache entry {}: no file '{}'", dir_.string(), name));
  return it->second.view();
}

struct Cache::Counters {
  Counters(const std::filesystem::path& root, Logger* log) : lease(root, log) {}
  std::atomic<int> damaged{0};
  Lease lease;
};

Cache::Cache(std::filesystem::path root, Logger* log)
    : root_(std::move(root)), log_(log), counters_(std::make_unique<Counters>(root_, log)) {
  CreateDirectories(root_);
  if (const char* stage = std::getenv(kInjectWriteFailureVariable); stage != nullptr) inject_write_failure_ = stage;
}

Cache::~Cache() = default;

int Cache::damaged_count() const { return counters_->damaged.load(); }

std::filesystem::path Cache::EntryDir(std::string_view stage, const Digest& key) const {
  const std::string hex = key.Hex();
  return root_ / std::string(stage) / hex.substr(0, 2) / hex;
}

void Cache::MoveToTrash(const std::filesystem::path& dir, std::string_view stage) const {
  const std::filesystem::path trash = root_ / std::string(stage) / ".trash";
  CreateDirectories(trash);
  const std::filesystem::path dest = trash / UniqueTempName(dir.filename().string());
  if (std::rename(dir.c_str(), dest.c_str()) != 0) return;  // already moved by another process
  std::error_code ec;
  std::filesystem::remove_all(dest, ec);
}

int Cache::SweepStaleTemporaries() const {
  int removed = 0;
  std::error_code ec;
  for (const auto& stage : std::filesystem::directory_iterator(root_, ec)) {
    for (const char* area : {".tmp", ".trash"}) {
      const std::filesystem::path dir = stage.path() / area;
      if (!std::filesystem::is_directory(dir, ec)) continue;
      for (const auto& e : std::filesystem::directory_iterator(dir, ec)) {
        if (!IsStaleTempName(e.path().filename().string())) continue;
        std::filesystem::remove_all(e.path(), ec);
        ++removed;
      }
    }
  }
  return removed + RemoveDeadLeases(root_);
}

void Cache::Discard(std::string_view stage, const Digest& key, const std::string& reason) const {
  counters_->damaged.fetch_add(1);
  if (log_ != nullptr)
    log_->Warn("cache entry {}/{} is damaged ({}); recomputing it", stage, key.Hex(), reason);
  MoveToTrash(EntryDir(stage, key), stage);
}

std::optional<CacheEntry> Cache::Lookup(std::string_view stage, const Digest& key, Load load, bool* was_damaged) const {
  if (was_damaged != nullptr) *was_damaged = false;
  const std::filesystem::path dir = EntryDir(stage, key);
  counters_->lease.Pin(stage, key.Hex());  // before the entry is looked at (lease.h)
  std::error_code ec;
  if (!std::filesystem::is_directory(dir, ec)) return std::nullopt;

  auto damaged = [&](const std::string& reason) -> std::optional<CacheEntry> {
    if (was_damaged != nullptr) *was_damaged = true;
    Discard(stage, key, reason);
    return std::nullopt;
  };
  const auto manifest_text = TryReadFile(dir / kManifestName);
  if (!manifest_text) {
    // A directory without a manifest can only be a partial copy made by hand; a concurrent
    // writer renames complete directories only.
    return damaged("no manifest");
  }
  nlohmann::json manifest = nlohmann::json::parse(*manifest_text, nullptr, /*allow_exceptions=*/false);
  if (manifest.is_discarded() || !manifest.is_object()) return damaged("manifest is not valid JSON");
  if (!HasOurFieldTypes(manifest)) return damaged("manifest has a field of the wrong type");
  if (manifest.value("format", "") != kFormat || manifest.value("format_version", 0) != kFormatVersion)
    return damaged("unknown manifest format");
  if (manifest.value("key", "") != key.Hex() || manifest.value("stage", "") != stage)
    return damaged("manifest names another key");
  if (!manifest.contains("files") || !manifest["files"].is_array()) return damaged("manifest has no file list");

  std::map<std::string, CacheEntry::Contents> files;
  for (const nlohmann::json& f : manifest["files"]) {
    const std::string name = f.value("name", "");
    const uint64_t size = f.value("size", uint64_t{0});
    Digest expected;
    // A name with a '/' would read outside the entry (an absolute "/dev/zero" without end).
    if (name.empty() || name.find('/') != std::string::npos || name == "." || name == ".." ||
        !Digest::FromHex(f.value("xxh3_128", ""), &expected))
      return damaged("manifest file record is malformed");
    CacheEntry::Contents contents;
    // Large files (a session's TSDF, mesh, cloud) are mapped rather than read: see MappedFile.
    if (size >= kMapFileBytes) {
      auto mapped = MappedFile::Open(dir / name);
      if (!mapped) return damaged(fmt::format("file '{}' is missing", name));
      contents.mapped = std::make_shared<const MappedFile>(std::move(*mapped));
    } else {
      auto bytes = TryReadFile(dir / name);
      if (!bytes) return damaged(fmt::format("file '{}' is missing", name));
      contents.bytes = std::move(*bytes);
    }
    const std::string_view bytes = contents.view();
    if (bytes.size() != size)
      return damaged(fmt::format("file '{}' has {} bytes, manifest says {}", name, bytes.size(), size));
    if (HashBytes(bytes.data(), bytes.size()) != expected)
      return damaged(fmt::format("file '{}' fails its checksum", name));
    if (load == Load::kKeepFiles) files.emplace(name, std::move(contents));
  }
  ::utimensat(AT_FDCWD, dir.c_str(), nullptr, 0);  // used now; failure (a read-only cache) is harmless
  return CacheEntry(dir, std::move(manifest), std::move(files));
}

std::unique_ptr<EntryWriter> Cache::Create(std::string_view stage, const StageKey& key, int version) const {
  counters_->lease.Pin(stage, key.digest.Hex());
  return std::unique_ptr<EntryWriter>(new EntryWriter(this, std::string(stage), key, version));
}

EntryWriter::EntryWriter(const Cache* cache, std::string stage, StageKey key, int version)
    : cache_(cache), stage_(std::move(stage)), key_(std::move(key)), version_(version) {
  const std::filesystem::path tmp_root = cache_->root() / stage_ / ".tmp";
  CreateDirectories(tmp_root);
  tmp_dir_ = tmp_root / UniqueTempName(key_.digest.Hex());
  CreateDirectories(tmp_dir_);
}

EntryWriter::~EntryWriter() {
  if (!committed_) {
    std::error_code ec;
    std::filesystem::remove_all(tmp_dir_, ec);
  }
}

void EntryWriter::AddFile(const std::string& name, std::string_view bytes) {
  if (name.empty() || name == kManifestName || name.find('/') != std::string::npos)
    throw std::invalid_argument("EntryWriter::AddFile: bad file name '" + name + "'");
  WriteFile(tmp_dir_ / name, bytes);
  files_.push_back({{"name", name}, {"size", bytes.size()}, {"xxh3_128", HashBytes(bytes.data(), bytes.size()).Hex()}});
}

EntryWriter::Result EntryWriter::Commit(bool replace) {
  nlohmann::json manifest = {{"format", kFormat},
                             {"format_version", kFormatVersion},
                             {"stage", stage_},
                             {"stage_version", version_},
                             {"key", key_.digest.Hex()},
                             {"ingredients", key_.ingredients},
                             {"files", files_},
                             {"meta", meta_}};
  if (!cache_->inject_write_failure_.empty() && cache_->inject_write_failure_ == stage_)
    throw IoError(fmt::format("{}: write failed: injected failure ({}={})", (tmp_dir_ / kManifestName).string(),
                              kInjectWriteFailureVariable, stage_));
  WriteFile(tmp_dir_ / kManifestName, manifest.dump(1));
  const std::filesystem::path target = cache_->EntryDir(stage_, key_.digest);
  CreateDirectories(target.parent_path());
  bool replaced = false;
  std::error_code ec;
  if (replace && std::filesystem::exists(target, ec)) {
    cache_->MoveToTrash(target, stage_);
    replaced = true;
  }
  if (std::rename(tmp_dir_.c_str(), target.c_str()) == 0) {
    committed_ = true;
    return replaced ? Result::kReplaced : Result::kInstalled;
  }
  const int err = errno;
  if (err == ENOTEMPTY || err == EEXIST) return Result::kAlreadyPresent;  // the destructor drops our copy
  throw IoError(fmt::format("{}: cannot install cache entry: {}", target.string(), std::strerror(err)));
}

}  // namespace recon
