// Image encoding and decoding in memory: PNG/JPEG through libpng and libjpeg-turbo, float32 depth EXR through OpenEXR.
#pragma once

#include <opencv2/core.hpp>

#include <string>
#include <string_view>

namespace recon {

// Decodes PNG or JPEG bytes as OpenCV's imdecode with IMREAD_UNCHANGED would: 8- or 16-bit, 1, 3
// (BGR) or 4 (BGRA) channels, no gamma or orientation applied. Empty Mat when undecodable.
cv::Mat DecodeImage(std::string_view bytes);

// Encodes an 8- or 16-bit image as PNG; level 0 (none) .. 9 (smallest). Throws IoError on failure.
std::string EncodePng(const cv::Mat& image, int level);

// Encodes a CV_32FC1 depth image (metres, 0 or NaN invalid) as a single-channel float EXR ("Z"),
// uncompressed or ZIP-compressed. The output is deterministic for equal input.
std::string EncodeDepthExr(const cv::Mat& depth, bool compress = false);

// Our own lossless image blob for cache entries: "RCIM" magic, version, size and type, then the
// pixels compressed with zstd (level 1). Several times faster than PNG to write and to read.
std::string EncodeImageBlob(const cv::Mat& image);
// Inverse of EncodeImageBlob; empty Mat when the bytes are not such a blob (or are truncated).
cv::Mat DecodeImageBlob(std::string_view bytes);

// Decodes a float EXR depth image (channel "Z", else "Y", "R" or the only channel) into CV_32FC1.
// Returns false with a reason in `error` when the bytes are not such an EXR.
bool DecodeDepthExr(std::string_view bytes, cv::Mat* depth, std::string* error);
// The same through OpenEXR alone. DecodeDepthExr copies the pixels of the cache's own layout (one
// FLOAT channel, uncompressed scan lines) straight out of the bytes and uses this for anything else;
// tests compare the two.
bool DecodeDepthExrWithOpenExr(std::string_view bytes, cv::Mat* depth, std::string* error);

}  // namespace recon
