// File helpers: whole-file reads, atomic writes (temporary name + rename), unique temporary names.
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <string_view>

namespace recon {

namespace fs = std::filesystem;

// Reads a whole file; std::nullopt when it cannot be opened or read (errno is kept).
std::optional<std::string> TryReadFile(const fs::path& path);

// A whole file mapped read-only (large cache files: no copy, and no page faults on a fresh buffer,
// which cost ~2.5 ms per MB on this kind of virtual machine). The file must not be truncated while
// mapped (cache entries are immutable).
class MappedFile {
 public:
  // std::nullopt when the file cannot be opened or mapped (errno is kept).
  static std::optional<MappedFile> Open(const fs::path& path);
  MappedFile(MappedFile&& other) noexcept;
  MappedFile& operator=(MappedFile&& other) noexcept;
  MappedFile(const MappedFile&) = delete;
  MappedFile& operator=(const MappedFile&) = delete;
  ~MappedFile();
  std::string_view bytes() const { return {static_cast<const char*>(data_), size_}; }

 private:
  MappedFile(void* data, size_t size) : data_(data), size_(size) {}
  void* data_ = nullptr;
  size_t size_ = 0;
};

// Reads a whole input file; throws InputError naming the file.
std::string ReadInputFile(const fs::path& path);

// Writes `data` to `path` through a unique temporary name in the same directory and a rename, so
// that readers see either the old file or the complete new one (also after kill -9). `sync` adds an
// fsync of the file and its directory, for durability across power loss. Throws IoError.
void WriteFileAtomic(const fs::path& path, std::string_view data, bool sync = false);

// Writes `data` to `path` in place (no rename); `sync` flushes it to disk. Throws IoError.
void WriteFile(const fs::path& path, std::string_view data, bool sync = false);

// Creates a directory and its parents; throws IoError.
void CreateDirectories(const fs::path& dir);

// A name unique to this process and call: "<stem>~<host>~<pid>~<counter>~<random>.tmp".
std::string UniqueTempName(std::string_view stem);

// True when `name` was made by UniqueTempName on this host by a process that no longer runs (a
// writer killed mid-way): such leftovers can be removed safely, also while other runs are active.
bool IsStaleTempName(const std::string& name);

// Flushes a directory's entries (after a rename into it). Failures are ignored.
void SyncDirectory(const fs::path& dir);

}  // namespace recon
