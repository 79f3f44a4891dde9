#include "pipeline/core/compress.h"

#include <zstd.h>

#include "pipeline/core/error.h"

namespace recon {

std::string CompressBytes(std::string_view bytes) {
  std::string out(ZSTD_compressBound(bytes.size()), '\0');
  const size_t n = ZSTD_compress(out.data(), out.size(), bytes.data(), bytes.size(), 1);
  if (ZSTD_isError(n)) throw IoError(std::string("zstd compression failed: ") + ZSTD_getErrorName(n));
  out.resize(n);
  return out;
}

bool DecompressBytes(std::string_view compressed, std::string* out, std::string* error, uint64_t max_size) {
  const unsigned long long size = ZSTD_getFrameContentSize(compressed.data(), compressed.size());
  if (size == ZSTD_CONTENTSIZE_ERROR || size == ZSTD_CONTENTSIZE_UNKNOWN) {
    if (error != nullptr) *error = "not a zstd frame with a recorded size";
    return false;
  }
  if (size > max_size) {
    if (error != nullptr) *error = "decompressed size " + std::to_string(size) + " is out of range";
    return false;
  }
  std::string buffer(static_cast<size_t>(size), '\0');
  const size_t n = ZSTD_decompress(buffer.data(), buffer.size(), compressed.data(), compressed.size());
  if (ZSTD_isError(n) || n != size) {
    if (error != nullptr)
      *error = std::string("damaged or truncated zstd data: ") + (ZSTD_isError(n) ? ZSTD_getErrorName(n) : "short");
    return false;
  }
  *out = std::move(buffer);
  return true;
}

}  // namespace recon
