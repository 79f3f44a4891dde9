// Whole-buffer lossless compression for cache files (zstd, level 1: ~0.6 GB/s per core here, and
// several times smaller for sparse data such as a TSDF volume's blocks).
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <string>
#include <string_view>

namespace recon {

// Runs fn(i) for every i < n, in any order and possibly at once (a run's RunContext::ParallelFor).
using ForEachIndex = std::function<void(size_t n, const std::function<void(size_t)>& fn)>;

// Bytes compressed in pieces of kCompressChunkBytes, one zstd frame each (recording its size), the
// frames concatenated in order: a valid zstd stream that `zstd -d` reads. With `for_each` the pieces
// are compressed in parallel; the bytes are the same either way, whatever the number of threads.
// Throws IoError on failure.
constexpr size_t kCompressChunkBytes = size_t{4} << 20;
std::string CompressBytes(std::string_view bytes, const ForEachIndex& for_each = {});

// Inverse of CompressBytes (any sequence of zstd frames that record their sizes). False with a
// reason in `error` when the bytes are not such frames, are damaged, or would decompress to more
// than `max_size` bytes (checked before allocating).
bool DecompressBytes(std::string_view compressed, std::string* out, std::string* error,
                     uint64_t max_size = uint64_t{1} << 36);

}  // namespace recon
