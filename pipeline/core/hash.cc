#include "pipeline/core/hash.h"

#define XXH_INLINE_ALL
#include <xxhash.h>

#include <cstdio>
#include <cstring>
#include <memory>
#include <vector>

#include "pipeline/core/error.h"

namespace recon {

std::string Digest::Hex() const {
  char buf[33];
  std::snprintf(buf, sizeof(buf), "%016llx%016llx", static_cast<unsigned long long>(high),
                static_cast<unsigned long long>(low));
  return std::string(buf, 32);
}

bool Digest::FromHex(std::string_view hex, Digest* out) {
  if (hex.size() != 32) return false;
  uint64_t parts[2] = {0, 0};
  for (size_t i = 0; i < 32; ++i) {
    const char c = hex[i];
    int v;
    if (c >= '0' && c <= '9') v = c - '0';
    else if (c >= 'a' && c <= 'f') v = c - 'a' + 10;
    else return false;
    parts[i / 16] = (parts[i / 16] << 4) | static_cast<uint64_t>(v);
  }
  out->high = parts[0];
  out->low = parts[1];
  return true;
}

Digest HashBytes(const void* data, size_t size) {
  const XXH128_hash_t h = XXH3_128bits(data, size);
  return Digest{h.high64, h.low64};
}

void AppendDigest(std::string* blob) {
  const Digest d = HashBytes(blob->data(), blob->size());
  blob->append(reinterpret_cast<const char*>(&d.high), sizeof(d.high));
  blob->append(reinterpret_cast<const char*>(&d.low), sizeof(d.low));
}

bool HasValidDigest(std::string_view blob) {
  if (blob.size() < 16) return false;
  const size_t payload = blob.size() - 16;
  Digest stored;
  std::memcpy(&stored.high, blob.data() + payload, 8);
  std::memcpy(&stored.low, blob.data() + payload + 8, 8);
  return HashBytes(blob.data(), payload) == stored;
}

Digest HashFile(const std::filesystem::path& path) {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (f == nullptr) throw InputError(path.string() + ": cannot open for reading");
  Hasher hasher;
  // One buffer per thread, not zeroed per file (a fresh zeroed 1 MiB per input file was a third of
  // the hashing's time on a warm re-run). Read, not mapped: an input truncated meanwhile is then a
  // read error, not SIGBUS.
  constexpr size_t kBuffer = size_t{1} << 20;
  thread_local const std::unique_ptr<char[]> buffer(new char[kBuffer]);
  char* const buf = buffer.get();
  size_t n;
  while ((n = std::fread(buf, 1, kBuffer, f)) > 0) hasher.Update(buf, n);
  const bool failed = std::ferror(f) != 0;
  std::fclose(f);
  if (failed) throw InputError(path.string() + ": read error");
  return hasher.Finish();
}

struct Hasher::State {
  XXH3_state_t xxh;
};

Hasher::Hasher() : state_(std::make_unique<State>()) { XXH3_128bits_reset(&state_->xxh); }
Hasher::~Hasher() = default;

Hasher& Hasher::Update(const void* data, size_t size) {
  XXH3_128bits_update(&state_->xxh, data, size);
  return *this;
}

Hasher& Hasher::Field(std::string_view s) {
  const uint64_t n = s.size();
  Update(&n, sizeof(n));
  return Update(s.data(), s.size());
}

Digest Hasher::Finish() const {
  const XXH128_hash_t h = XXH3_128bits_digest(&state_->xxh);
  return Digest{h.high64, h.low64};
}

}  // namespace recon
