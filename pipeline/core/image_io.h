// Image encoding and decoding in memory: PNG/JPEG through libpng and libjpeg-turbo, float32 depth EXR through OpenEXR.
#pragma once

#include <opencv2/core.hpp>

#include <string>
#include <string_view>

namespace recon {

// The largest image the decoders below accept: under 2^15 pixels a side and at most 2^25 pixels
// (e.g. 8192 x 4096), far above any RGB-D frame. A header alone can claim any size; the bound keeps a
// few such bytes from allocating (and clearing) gigabytes before the data runs out.
inline bool ImageSizeAllowed(long long width, long long height) {
  return width > 0 && height > 0 && width < (1 << 15) && height < (1 << 15) && width * height <= (1ll << 25);
}

// Decodes PNG or JPEG bytes as OpenCV's imdecode with IMREAD_UNCHANGED would: 8- or 16-bit, 1, 3
// (BGR) or 4 (BGRA) channels, no gamma or orientation applied. Empty Mat when undecodable.
cv::Mat DecodeImage(std::string_view bytes);

// Encodes an 8- or 16-bit image as PNG; level 0 (none) .. 9 (smallest). Throws IoError on failure.
std::string EncodePng(const cv::Mat& image, int level);

// Encodes an 8-bit BGR (CV_8UC3) or grey (CV_8UC1) image as JPEG, quality 1..100, 4:2:0 chroma.
// Throws IoError on failure.
std::string EncodeJpeg(const cv::Mat& image, int quality);

// Encodes a CV_32FC1 depth image (metres, 0 or NaN invalid) as a single-channel float EXR ("Z"),
// uncompressed or ZIP-compressed. The output is deterministic for equal input.
std::string EncodeDepthExr(const cv::Mat& depth, bool compress = false);

// Our own lossless image blob for cache entries: "RCIM" magic, version, size and type, then the
// pixels compressed with zstd (level 1); 8-bit 3-channel images as predicted colour-difference planes
// first (half the size of the raw pixels' zstd). Several times faster than PNG to write and to read.
std::string EncodeImageBlob(const cv::Mat& image);
// Inverse of EncodeImageBlob; empty Mat when the bytes are not such a blob (or are truncated).
cv::Mat DecodeImageBlob(std::string_view bytes);

// The depth of one sensor unit, metres: float(1 / units_per_metre). A 16-bit depth PNG decodes to
// float(k) * DepthStep(units) (OpenCV's convertTo computes exactly that).
float DepthStep(double units_per_metre);
// Our own lossless blob for a CV_32FC1 depth image ("RCDZ"), for cache entries: where the pixels are
// whole sensor units (k * DepthStep(units_per_metre), k < 2^16, as every decoded and median-filtered
// Kinect depth is), the 16-bit units plus the few other pixels bit for bit; otherwise the floats'
// bytes in planes. zstd level 1 either way. A tenth of the uncompressed EXR on TUM depth.
std::string EncodeDepthBlob(const cv::Mat& depth, double units_per_metre);
// Inverse of EncodeDepthBlob, bit for bit. False with a reason in `error` when the bytes are not such
// a blob, are truncated or damaged.
bool DecodeDepthBlob(std::string_view bytes, cv::Mat* depth, std::string* error);

// Decodes a float EXR depth image (channel "Z", else "Y", "R" or the only channel) into CV_32FC1.
// Returns false with a reason in `error` when the bytes are not such an EXR.
bool DecodeDepthExr(std::string_view bytes, cv::Mat* depth, std::string* error);
// The same through OpenEXR alone. DecodeDepthExr copies the pixels of the cache's own layout (one
// FLOAT channel, uncompressed scan lines) straight out of the bytes and uses this for anything else;
// tests compare the two.
bool DecodeDepthExrWithOpenExr(std::string_view bytes, cv::Mat* depth, std::string* error);

}  // namespace recon
