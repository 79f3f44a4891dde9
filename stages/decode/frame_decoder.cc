#include "stages/decode/frame_decoder.h"

#include <fmt/format.h>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include <cerrno>
#include <cstring>

#include "pipeline/core/error.h"
#include "pipeline/core/fs.h"
#include "pipeline/core/image_io.h"

namespace recon {
namespace {

enum class Kind { kPng, kJpeg, kExr, kOther };

Kind Sniff(const std::string& b) {
  if (b.size() >= 8 && std::memcmp(b.data(), "\x89PNG\r\n\x1a\n", 8) == 0) return Kind::kPng;
  if (b.size() >= 3 && std::memcmp(b.data(), "\xff\xd8\xff", 3) == 0) return Kind::kJpeg;
  if (b.size() >= 4 && std::memcmp(b.data(), "\x76\x2f\x31\x01", 4) == 0) return Kind::kExr;
  return Kind::kOther;
}

// libpng and libjpeg may hand back a partly decoded image for a truncated file; the end markers
// tell a complete file from a truncated one.
bool LooksComplete(const std::string& b, Kind kind) {
  if (kind == Kind::kPng) {
    static const char kIend[] = "IEND\xae\x42\x60\x82";
    return b.size() >= 20 && std::memcmp(b.data() + b.size() - 8, kIend, 8) == 0;
  }
  if (kind == Kind::kJpeg) {
    size_t end = b.size();
    while (end > 2 && b[end - 1] == '\0') --end;  // some writers pad
    return end >= 4 && static_cast<unsigned char>(b[end - 2]) == 0xff && static_cast<unsigned char>(b[end - 1]) == 0xd9;
  }
  return true;
}

std::string ReadFrameFile(const fs::path& path, const std::string& label) {
  std::error_code ec;
  if (!fs::exists(path, ec)) throw InputError(label + ": file does not exist");
  auto bytes = TryReadFile(path);
  if (!bytes) throw InputError(label + ": cannot read: " + std::strerror(errno));
  if (bytes->empty()) throw InputError(label + ": file is empty");
  return std::move(*bytes);
}

}  // namespace

std::string FrameFileLabel(const FrameRecord& f, bool depth) {
  return depth ? fmt::format("{} ({})", f.depth, f.depth_line) : fmt::format("{} ({})", f.rgb, f.rgb_line);
}

FrameDecoder::FrameDecoder(const SessionInfo& session, const DecodeOptions& options) : session_(&session) {
  const Intrinsics& k = session.intrinsics;
  undistort_ = options.undistort && k.HasDistortion();
  out_intrinsics_ = undistort_ ? k.Undistorted() : k;
  if (undistort_) {
    const cv::Matx33d K(k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1);
    const cv::Mat d = (cv::Mat_<double>(1, 5) << k.dist[0], k.dist[1], k.dist[2], k.dist[3], k.dist[4]);
    // The undistorted image keeps the same camera matrix, so only the distortion terms change.
    cv::initUndistortRectifyMap(K, d, cv::Mat(), K, cv::Size(k.width, k.height), CV_32FC1, map_x_, map_y_);
  }
}

cv::Mat FrameDecoder::ReadColour(const FrameRecord& f) const {
  const std::string label = FrameFileLabel(f, false);
  const std::string bytes = ReadFrameFile(session_->dir / f.rgb, label);
  const Kind kind = Sniff(bytes);
  if (kind != Kind::kPng && kind != Kind::kJpeg) throw InputError(label + ": not a PNG or JPEG image");
  if (!LooksComplete(bytes, kind)) throw InputError(label + ": image is truncated (no end marker)");
  cv::Mat img = DecodeImage(bytes);
  if (img.empty()) throw InputError(label + ": cannot decode the image (corrupt file)");
  if (img.depth() == CV_16U) img.convertTo(img, CV_8U, 1.0 / 257.0);
  if (img.depth() != CV_8U) throw InputError(label + ": colour image must be 8- or 16-bit");
  if (img.channels() == 1) cv::cvtColor(img, img, cv::COLOR_GRAY2BGR);
  else if (img.channels() == 4) cv::cvtColor(img, img, cv::COLOR_BGRA2BGR);
  return img;
}

cv::Mat FrameDecoder::ReadDepth(const FrameRecord& f) const {
  const std::string label = FrameFileLabel(f, true);
  const std::string bytes = ReadFrameFile(session_->dir / f.depth, label);
  const Kind kind = Sniff(bytes);
  if (kind == Kind::kExr) {
    cv::Mat depth;
    std::string error;
    if (!DecodeDepthExr(bytes, &depth, &error)) throw InputError(label + ": cannot read EXR depth: " + error);
    return depth;
  }
  if (kind != Kind::kPng) throw InputError(label + ": depth must be a 16-bit PNG or a float EXR");
  if (!LooksComplete(bytes, kind)) throw InputError(label + ": image is truncated (no end marker)");
  const cv::Mat raw = DecodeImage(bytes);
  if (raw.empty()) throw InputError(label + ": cannot decode the image (corrupt file)");
  if (raw.channels() != 1)
    throw InputError(fmt::format("{}: depth image has {} channels; expected one", label, raw.channels()));
  if (raw.depth() != CV_16U)
    throw InputError(fmt::format("{}: depth image is {}-bit; expected a 16-bit PNG ({} units per metre)", label,
                                 raw.depth() == CV_8U ? 8 : 32, session_->depth_scale));
  cv::Mat depth;
  raw.convertTo(depth, CV_32F, 1.0 / session_->depth_scale);
  return depth;
}

DecodedFrame FrameDecoder::Decode(const FrameRecord& f) const {
  DecodedFrame out;
  out.t = f.t;
  cv::Mat colour = ReadColour(f);
  cv::Mat depth = ReadDepth(f);
  const Intrinsics& k = session_->intrinsics;
  if (colour.cols != k.width || colour.rows != k.height)
    throw InputError(fmt::format("{}: image is {}x{} but the camera ({}) is {}x{}", FrameFileLabel(f, false),
                                 colour.cols, colour.rows, session_->intrinsics_source, k.width, k.height));
  if (depth.size() != colour.size())
    throw InputError(fmt::format("{}: depth is {}x{} but colour is {}x{}", FrameFileLabel(f, true), depth.cols,
                                 depth.rows, colour.cols, colour.rows));
  cv::patchNaNs(depth, 0.0);
  depth.setTo(0.0f, (depth < 0.0f) | (depth > 1e6f));  // negative or infinite: invalid
  if (undistort_) {
    cv::remap(colour, out.colour, map_x_, map_y_, cv::INTER_LINEAR, cv::BORDER_CONSTANT);
    // Nearest neighbour: interpolating depth across an edge would invent surfaces.
    cv::remap(depth, out.depth, map_x_, map_y_, cv::INTER_NEAREST, cv::BORDER_CONSTANT);
  } else {
    out.colour = colour;
    out.depth = depth;
  }
  return out;
}

}  // namespace recon
