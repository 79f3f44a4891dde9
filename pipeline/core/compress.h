// Whole-buffer lossless compression for cache files (zstd, level 1: ~0.4 GB/s here, and several times
// smaller for sparse data such as a TSDF volume's blocks).
#pragma once

#include <cstdint>
#include <string>
#include <string_view>

namespace recon {

// One zstd frame that records its decompressed size. Throws IoError on failure.
std::string CompressBytes(std::string_view bytes);

// Inverse of CompressBytes. False with a reason in `error` when the bytes are not such a frame, are
// damaged, or would decompress to more than `max_size` bytes (checked before allocating).
bool DecompressBytes(std::string_view compressed, std::string* out, std::string* error,
                     uint64_t max_size = uint64_t{1} << 36);

}  // namespace recon
