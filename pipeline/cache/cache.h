// Content-addressed stage cache (DESIGN.md contracts 1-4).
//
// Layout under the cache root:
//   <stage>/<kk>/<key>/manifest.json + files   a complete entry (kk = the key's first two hex digits)
//   <stage>/.tmp/<key>.<unique>/               an entry being written (never read)
//   <stage>/.trash/                            damaged or replaced entries, removed right away
//   .leases/                                   which entries running processes use (lease.h)
// An entry is written into .tmp, its manifest (files, sizes, checksums, key ingredients) last, and
// then the directory is renamed into place. Entries are immutable: a writer that finds the entry
// already present discards its own copy. An entry whose manifest or files do not check out is a
// miss: it is moved to .trash with a warning. Every entry a Cache looks up or writes is pinned in
// the process's lease first, so that `recon gc` leaves it alone while the process runs, and a hit
// marks the entry used now (the entry folder's modification time, which gc's --older-than and
// --max-size order by).
#pragma once

#include <nlohmann/json.hpp>

#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <string_view>

#include "pipeline/core/fs.h"
#include "pipeline/core/hash.h"
#include "pipeline/core/log.h"

namespace recon {

// Builds a cache key from everything a result depends on, and nothing else: the stage name and
// version, the stage's options in canonical form, and named inputs (upstream keys, content hashes).
class KeyBuilder {
 public:
  KeyBuilder(std::string_view stage, int version);
  KeyBuilder& Options(std::string_view canonical);
  KeyBuilder& Input(std::string_view name, const Digest& digest);
  KeyBuilder& Value(std::string_view name, std::string_view value);
  Digest Finish() const;
  // The ingredients as JSON, recorded in the entry's manifest (so that `recon compare` can say
  // which option or input differs).
  const nlohmann::json& Ingredients() const { return ingredients_; }

 private:
  std::unique_ptr<Hasher> hasher_;
  nlohmann::json ingredients_;
};

// A stage key together with its ingredients.
struct StageKey {
  Digest digest;
  nlohmann::json ingredients;
};
StageKey MakeKey(const KeyBuilder& builder);

// A verified, complete cache entry. File contents are loaded on request.
class CacheEntry {
 public:
  // One file's contents: read into memory, or (large files) mapped.
  struct Contents {
    std::string bytes;
    std::shared_ptr<const MappedFile> mapped;
    std::string_view view() const { return mapped ? mapped->bytes() : std::string_view(bytes); }
  };
  CacheEntry(std::filesystem::path dir, nlohmann::json manifest, std::map<std::string, Contents> files);
  const std::filesystem::path& dir() const { return dir_; }
  const nlohmann::json& manifest() const { return manifest_; }
  const nlohmann::json& meta() const { return manifest_["meta"]; }
  bool Has(std::string_view name) const;
  // Contents of a file, checked against the manifest at lookup; valid while the entry lives. Throws
  // std::out_of_range if absent.
  std::string_view File(std::string_view name) const;

 private:
  std::filesystem::path dir_;
  nlohmann::json manifest_;
  std::map<std::string, Contents, std::less<>> files_;
};

class Cache;

// Collects the files of a new entry in a temporary directory; Commit() installs it atomically.
// Destroying an uncommitted writer removes its temporary directory.
class EntryWriter {
 public:
  ~EntryWriter();
  EntryWriter(const EntryWriter&) = delete;
  EntryWriter& operator=(const EntryWriter&) = delete;

  void AddFile(const std::string& name, std::string_view bytes);
  void SetMeta(nlohmann::json meta) { meta_ = std::move(meta); }

  enum class Result { kInstalled, kAlreadyPresent, kReplaced };
  // Writes the manifest last and renames the entry into place. With `replace`, an existing entry
  // is moved aside first (used by --force); otherwise an existing entry wins and ours is dropped.
  Result Commit(bool replace = false);

 private:
  friend class Cache;
  EntryWriter(const Cache* cache, std::string stage, StageKey key, int version);

  const Cache* cache_;
  std::string stage_;
  StageKey key_;
  int version_;
  std::filesystem::path tmp_dir_;
  nlohmann::json files_ = nlohmann::json::array();
  nlohmann::json meta_ = nlohmann::json::object();
  bool committed_ = false;
};

// Fault injection for the tests of what a failed run leaves behind: with this environment variable
// set to a stage name, every new entry of that stage fails to write its manifest with IoError, as a
// full disk would make it fail (README, "Exit codes").
inline constexpr const char* kInjectWriteFailureVariable = "RECON_INJECT_WRITE_FAILURE";

class Cache {
 public:
  // `root` is created if missing. `log` receives the warnings about damaged entries.
  Cache(std::filesystem::path root, Logger* log);
  ~Cache();

  enum class Load { kVerifyOnly, kKeepFiles };
  // A complete entry whose manifest, sizes and checksums all check out; std::nullopt otherwise.
  // A damaged entry is moved to .trash and reported (one warning naming the entry and the fault).
  // `damaged` (optional) tells a damaged entry from an absent one.
  std::optional<CacheEntry> Lookup(std::string_view stage, const Digest& key, Load load = Load::kKeepFiles,
                                   bool* damaged = nullptr) const;

  std::unique_ptr<EntryWriter> Create(std::string_view stage, const StageKey& key, int version) const;

  // Moves an entry aside (e.g. a file failed to decode although its checksum matched).
  void Discard(std::string_view stage, const Digest& key, const std::string& reason) const;

  // Removes what writers killed mid-way left in the temporary areas (only this host's dead
  // processes' leftovers, so concurrent runs are unaffected) and the leases of ended processes.
  // Returns how many were removed.
  int SweepStaleTemporaries() const;

  std::filesystem::path EntryDir(std::string_view stage, const Digest& key) const;
  const std::filesystem::path& root() const { return root_; }
  Logger* log() const { return log_; }

  // Number of damaged entries found by this Cache object (reported in the run summary).
  int damaged_count() const;

 private:
  friend class EntryWriter;
  void MoveToTrash(const std::filesystem::path& dir, std::string_view stage) const;

  std::filesystem::path root_;
  Logger* log_;
  std::string inject_write_failure_;  // kInjectWriteFailureVariable's stage, or empty
  struct Counters;
  std::unique_ptr<Counters> counters_;
};

}  // namespace recon
