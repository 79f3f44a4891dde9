#include "pipeline/core/compress.h"

#include <zstd.h>

#include <memory>
#include <vector>

#include "pipeline/core/error.h"

namespace recon {
namespace {

std::string CompressFrame(std::string_view bytes) {
  // One context per thread, kept: creating one per call costs an allocation and a table reset.
  thread_local std::unique_ptr<ZSTD_CCtx, size_t (*)(ZSTD_CCtx*)> ctx(ZSTD_createCCtx(), ZSTD_freeCCtx);
  std::string out(ZSTD_compressBound(bytes.size()), '\0');
  const size_t n = ZSTD_compressCCtx(ctx.get(), out.data(), out.size(), bytes.data(), bytes.size(), 1);
  if (ZSTD_isError(n)) throw IoError(std::string("zstd compression failed: ") + ZSTD_getErrorName(n));
  out.resize(n);
  return out;
}

}  // namespace

std::string CompressBytes(std::string_view bytes, const ForEachIndex& for_each) {
  if (bytes.size() <= kCompressChunkBytes) return CompressFrame(bytes);
  const size_t chunks = (bytes.size() + kCompressChunkBytes - 1) / kCompressChunkBytes;
  std::vector<std::string> frames(chunks);
  auto one = [&](size_t i) { frames[i] = CompressFrame(bytes.substr(i * kCompressChunkBytes, kCompressChunkBytes)); };
  if (for_each) {
    for_each(chunks, one);
  } else {
    for (size_t i = 0; i < chunks; ++i) one(i);
  }
  size_t total = 0;
  for (const std::string& f : frames) total += f.size();
  std::string out;
  out.reserve(total);
  for (const std::string& f : frames) out += f;
  return out;
}

bool DecompressBytes(std::string_view compressed, std::string* out, std::string* error, uint64_t max_size) {
  auto fail = [&](const std::string& why) {
    if (error != nullptr) *error = why;
    return false;
  };
  // Every frame's recorded size first, so that nothing is allocated for a claim the bytes cannot back.
  uint64_t size = 0;
  size_t pos = 0;
  do {
    const std::string_view rest = compressed.substr(pos);
    const unsigned long long content = ZSTD_getFrameContentSize(rest.data(), rest.size());
    if (content == ZSTD_CONTENTSIZE_ERROR || content == ZSTD_CONTENTSIZE_UNKNOWN)
      return fail(pos == 0 ? "not a zstd frame with a recorded size"
                           : "bytes after zstd frame at offset " + std::to_string(pos) + " are not a zstd frame");
    const size_t frame = ZSTD_findFrameCompressedSize(rest.data(), rest.size());
    if (ZSTD_isError(frame)) return fail(std::string("damaged or truncated zstd data: ") + ZSTD_getErrorName(frame));
    if (content > max_size - size)
      return fail("decompressed size of more than " + std::to_string(max_size) + " bytes is out of range");
    size += content;
    pos += frame;
  } while (pos < compressed.size());
  std::string buffer(static_cast<size_t>(size), '\0');
  thread_local std::unique_ptr<ZSTD_DCtx, size_t (*)(ZSTD_DCtx*)> ctx(ZSTD_createDCtx(), ZSTD_freeDCtx);
  const size_t n = ZSTD_decompressDCtx(ctx.get(), buffer.data(), buffer.size(), compressed.data(), compressed.size());
  if (ZSTD_isError(n) || n != size)
    return fail(std::string("damaged or truncated zstd data: ") + (ZSTD_isError(n) ? ZSTD_getErrorName(n) : "short"));
  *out = std::move(buffer);
  return true;
}

}  // namespace recon
