// OpenEXR stays inside this file (STYLE.md: heavy libraries behind one writer).
#include <OpenEXR/ImfChannelList.h>
#include <OpenEXR/ImfFrameBuffer.h>
#include <OpenEXR/ImfHeader.h>
#include <OpenEXR/ImfIO.h>
#include <OpenEXR/ImfInputFile.h>
#include <OpenEXR/ImfOutputFile.h>
#include <OpenEXR/ImfStdIO.h>

#include <fmt/format.h>

#include <cstdint>
#include <cstring>

#include "pipeline/core/error.h"
#include "pipeline/core/image_io.h"

namespace recon {
namespace {

// Read-only IStream over bytes already in memory (avoids a copy into a std::istringstream).
class MemoryIStream : public Imf::IStream {
 public:
  explicit MemoryIStream(std::string_view bytes) : Imf::IStream("<memory>"), bytes_(bytes) {}
  bool isMemoryMapped() const override { return true; }
  char* readMemoryMapped(int n) override {
    Check(n);
    char* p = const_cast<char*>(bytes_.data()) + pos_;
    pos_ += static_cast<uint64_t>(n);
    return p;
  }
  bool read(char c[], int n) override {
    Check(n);
    std::memcpy(c, bytes_.data() + pos_, static_cast<size_t>(n));
    pos_ += static_cast<uint64_t>(n);
    return pos_ < bytes_.size();
  }
  uint64_t tellg() override { return pos_; }
  void seekg(uint64_t pos) override { pos_ = pos; }

 private:
  void Check(int n) const {
    // pos_ may be anything a corrupt offset table seeks to: pos_ + n must not wrap around.
    if (n < 0 || pos_ > bytes_.size() || static_cast<uint64_t>(n) > bytes_.size() - pos_)
      throw Iex::InputExc("unexpected end of EXR data");
  }
  std::string_view bytes_;
  uint64_t pos_ = 0;
};

// Write-only OStream into a std::string reserved up front (a std::ostringstream grows by doubling,
// each step a reallocation, a copy and fresh pages to fault in, then copies once more in str()).
class MemoryOStream : public Imf::OStream {
 public:
  explicit MemoryOStream(size_t expected) : Imf::OStream("<memory>") { bytes_.reserve(expected); }
  void write(const char c[], int n) override {
    const size_t count = static_cast<size_t>(n);
    if (pos_ == bytes_.size()) {
      bytes_.append(c, count);  // the usual case: no zero-filling first
    } else {                    // after a seekp back (the line offset table)
      if (pos_ + count > bytes_.size()) bytes_.resize(pos_ + count);
      std::memcpy(bytes_.data() + pos_, c, count);
    }
    pos_ += count;
  }
  uint64_t tellp() override { return pos_; }
  void seekp(uint64_t pos) override { pos_ = static_cast<size_t>(pos); }
  std::string Take() { return std::move(bytes_); }

 private:
  std::string bytes_;
  size_t pos_ = 0;
};

// What DecodeDepthExr needs to know of an EXR header before decoding, read without OpenEXR: the
// attributes are (name, type, int32 size, value) records up to an empty name. Little-endian hosts
// only, as the format itself.
struct ExrHeaderScan {
  bool plain = false;  // scan lines, single part, not deep
  bool one_float_channel = false, uncompressed = false, have_window = false;
  int32_t xmin = 0, ymin = 0, xmax = -1, ymax = -1;
  size_t end = 0;  // the first byte after the header (the line offset table)

  int64_t width() const { return int64_t{xmax} - xmin + 1; }
  int64_t height() const { return int64_t{ymax} - ymin + 1; }
};

// The int32 at `at` (EXR is little-endian, as the hosts this reads on).
int32_t ReadInt32(const unsigned char* at) {
  int32_t v;
  std::memcpy(&v, at, 4);
  return v;
}

// False when the bytes do not start with a complete EXR header.
bool ScanExrHeader(std::string_view bytes, ExrHeaderScan* h) {
  if constexpr (__BYTE_ORDER__ != __ORDER_LITTLE_ENDIAN__) return false;
  const auto* p = reinterpret_cast<const unsigned char*>(bytes.data());
  const size_t n = bytes.size();
  auto i32 = [&](size_t at) { return ReadInt32(p + at); };
  if (n < 8 || std::memcmp(p, "\x76\x2f\x31\x01", 4) != 0) return false;
  const auto version = static_cast<uint32_t>(i32(4));
  if ((version & 0xffu) != 2) return false;
  h->plain = (version & 0x1a00u) == 0;
  size_t pos = 8;
  auto read_string = [&](std::string_view* out) {
    const size_t start = pos;
    while (pos < n && p[pos] != 0) ++pos;
    if (pos >= n) return false;
    *out = std::string_view(reinterpret_cast<const char*>(p + start), pos - start);
    ++pos;
    return true;
  };
  for (;;) {
    std::string_view name, type;
    if (!read_string(&name)) return false;
    if (name.empty()) break;  // end of the header
    if (!read_string(&type) || pos + 4 > n) return false;
    const int32_t size = i32(pos);
    pos += 4;
    if (size < 0 || static_cast<size_t>(size) > n - pos) return false;
    const size_t value = pos, end = pos + static_cast<size_t>(size);
    if (name == "channels" && type == "chlist") {
      // name, int32 pixel type, uint8 pLinear + 3 reserved, int32 x and y sampling; "" ends the list.
      size_t q = value;
      int count = 0;
      bool ok = true;
      while (q < end && p[q] != 0) {
        while (q < end && p[q] != 0) ++q;
        if (q + 1 + 16 > end) return false;
        ++q;
        ok = ok && i32(q) == 2 && i32(q + 8) == 1 && i32(q + 12) == 1;  // FLOAT, no subsampling
        q += 16;
        ++count;
      }
      h->one_float_channel = ok && count == 1;
    } else if (name == "compression" && type == "compression" && size == 1) {
      h->uncompressed = p[value] == 0;
    } else if (name == "dataWindow" && type == "box2i" && size == 16) {
      h->xmin = i32(value);
      h->ymin = i32(value + 4);
      h->xmax = i32(value + 8);
      h->ymax = i32(value + 12);
      h->have_window = true;
    }
    pos = end;
  }
  h->end = pos;
  return true;
}

// The EXR files the cache holds are ours: one FLOAT channel, uncompressed scan lines. For those, the
// pixels are copied straight out of the bytes (0.03 ms instead of OpenEXR's 1.8 ms per 640x480 frame,
// paid by every stage that reads the filtered depth). Anything else, or anything that does not check
// out, goes through OpenEXR (false here).
bool DecodeOwnFloatExr(std::string_view bytes, const ExrHeaderScan& h, cv::Mat* depth) {
  if (!h.plain || !h.one_float_channel || !h.uncompressed || !h.have_window || h.xmax < h.xmin || h.ymax < h.ymin)
    return false;
  const auto* p = reinterpret_cast<const unsigned char*>(bytes.data());
  const size_t n = bytes.size();
  auto i32 = [&](size_t at) { return ReadInt32(p + at); };
  const int64_t width = h.width(), height = h.height();
  if (!ImageSizeAllowed(width, height)) return false;
  const size_t row_bytes = static_cast<size_t>(width) * sizeof(float);
  const size_t pos = h.end;
  if (pos + static_cast<size_t>(height) * 8 > n) return false;
  cv::Mat out(static_cast<int>(height), static_cast<int>(width), CV_32FC1);
  for (int64_t r = 0; r < height; ++r) {
    uint64_t offset;
    std::memcpy(&offset, p + pos + static_cast<size_t>(r) * 8, 8);
    if (offset > n || n - offset < 8 + row_bytes) return false;
    if (i32(offset) != h.ymin + r || i32(offset + 4) != static_cast<int32_t>(row_bytes)) return false;
    std::memcpy(out.ptr<float>(static_cast<int>(r)), p + offset + 8, row_bytes);
  }
  *depth = out;
  return true;
}

}  // namespace

std::string EncodeDepthExr(const cv::Mat& depth, bool compress) {
  if (depth.type() != CV_32FC1) throw IoError("EncodeDepthExr: expected a CV_32FC1 image");
  const cv::Mat data = depth.isContinuous() ? depth : depth.clone();
  Imf::Header header(data.cols, data.rows);
  // ZIP spends ~30 ms on a noisy 640x480 float image (and saves little on it); the cache
  // favours speed, so it stores depth uncompressed unless asked otherwise.
  header.compression() = compress ? Imf::ZIP_COMPRESSION : Imf::NO_COMPRESSION;
  header.channels().insert("Z", Imf::Channel(Imf::FLOAT));
  // Uncompressed: the pixels, a line offset table and a header of well under 4 KiB.
  MemoryOStream stream(data.total() * sizeof(float) + static_cast<size_t>(data.rows) * 8 + 4096);
  {
    Imf::OutputFile file(stream, header, 1);
    Imf::FrameBuffer fb;
    fb.insert("Z", Imf::Slice(Imf::FLOAT, const_cast<char*>(reinterpret_cast<const char*>(data.ptr<float>())),
                              sizeof(float), sizeof(float) * static_cast<size_t>(data.cols)));
    file.setFrameBuffer(fb);
    file.writePixels(data.rows);
  }
  return stream.Take();
}

bool DecodeDepthExr(std::string_view bytes, cv::Mat* depth, std::string* error) {
  // OpenEXR trusts the header: it allocates (and clears) what an attribute's size field claims (4 bytes
  // of a float 1.0 read as a size: 1 GB) and what the data window claims before it reads a pixel. So
  // the header is checked here first: every attribute inside the bytes, a data window of a size the
  // decoders accept.
  ExrHeaderScan header;
  if (__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__ && !ScanExrHeader(bytes, &header)) {
    *error = "not an EXR file, or its header is truncated";
    return false;
  }
  if (DecodeOwnFloatExr(bytes, header, depth)) return true;
  if (header.have_window && !ImageSizeAllowed(header.width(), header.height())) {
    *error = fmt::format("EXR data window {} x {} is not a size recon decodes", header.width(), header.height());
    return false;
  }
  return DecodeDepthExrWithOpenExr(bytes, depth, error);
}

bool DecodeDepthExrWithOpenExr(std::string_view bytes, cv::Mat* depth, std::string* error) {
  try {
    MemoryIStream stream(bytes);
    Imf::InputFile file(stream, 1);
    const Imath::Box2i dw = file.header().dataWindow();
    const int64_t wide = int64_t{dw.max.x} - dw.min.x + 1, high = int64_t{dw.max.y} - dw.min.y + 1;
    if (!ImageSizeAllowed(wide, high)) {
      *error = fmt::format("EXR data window {} x {} is not a size recon decodes", wide, high);
      return false;
    }
    const int width = static_cast<int>(wide), height = static_cast<int>(high);
    const Imf::ChannelList& channels = file.header().channels();
    const char* name = nullptr;
    for (const char* candidate : {"Z", "Y", "R", "depth", "D"})
      if (channels.findChannel(candidate) != nullptr) {
        name = candidate;
        break;
      }
    if (name == nullptr) {
      int count = 0;
      for (auto it = channels.begin(); it != channels.end(); ++it) {
        name = it.name();
        ++count;
      }
      if (count != 1) {
        *error = "EXR has no Z/Y/R/depth channel and more than one channel";
        return false;
      }
    }
    cv::Mat out(height, width, CV_32FC1);
    Imf::FrameBuffer fb;
    char* base = reinterpret_cast<char*>(out.ptr<float>()) -
                 (static_cast<ptrdiff_t>(dw.min.x) + static_cast<ptrdiff_t>(dw.min.y) * width) *
                     static_cast<ptrdiff_t>(sizeof(float));
    fb.insert(name, Imf::Slice(Imf::FLOAT, base, sizeof(float), sizeof(float) * static_cast<size_t>(width)));
    file.setFrameBuffer(fb);
    file.readPixels(dw.min.y, dw.max.y);
    *depth = out;
    return true;
  } catch (const std::exception& e) {
    *error = e.what();
    return false;
  }
}

}  // namespace recon
