// 128-bit content hashes (XXH3-128) used for cache keys, file checksums and content addressing.
#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <string_view>

namespace recon {

// A 128-bit digest; printed as 32 lowercase hex digits.
struct Digest {
  uint64_t high = 0;
  uint64_t low = 0;

  std::string Hex() const;
  static bool FromHex(std::string_view hex, Digest* out);
  bool operator==(const Digest& o) const { return high == o.high && low == o.low; }
  bool operator!=(const Digest& o) const { return !(*this == o); }
};

// Digest of a byte range.
Digest HashBytes(const void* data, size_t size);
inline Digest HashString(std::string_view s) { return HashBytes(s.data(), s.size()); }

// The trailer of recon's cache blobs: the digest of everything before it, high then low 64 bits
// (host byte order). AppendDigest adds it; HasValidDigest checks it (false when shorter than 16 bytes).
void AppendDigest(std::string* blob);
bool HasValidDigest(std::string_view blob);

// Digest of a file's content; throws InputError naming the file when it cannot be read.
Digest HashFile(const std::filesystem::path& path);

// Incremental hasher. Fields are length-prefixed so that ("ab","c") and ("a","bc") differ.
class Hasher {
 public:
  Hasher();
  ~Hasher();
  Hasher(const Hasher&) = delete;
  Hasher& operator=(const Hasher&) = delete;

  Hasher& Update(const void* data, size_t size);
  // Adds a length-prefixed field.
  Hasher& Field(std::string_view s);
  Digest Finish() const;

 private:
  struct State;
  std::unique_ptr<State> state_;
};

}  // namespace recon
