// OpenEXR stays inside this file (STYLE.md: heavy libraries behind one writer).
#include <OpenEXR/ImfChannelList.h>
#include <OpenEXR/ImfFrameBuffer.h>
#include <OpenEXR/ImfHeader.h>
#include <OpenEXR/ImfIO.h>
#include <OpenEXR/ImfInputFile.h>
#include <OpenEXR/ImfOutputFile.h>
#include <OpenEXR/ImfStdIO.h>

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
    if (n < 0 || pos_ + static_cast<uint64_t>(n) > bytes_.size()) throw Iex::InputExc("unexpected end of EXR data");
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
  try {
    MemoryIStream stream(bytes);
    Imf::InputFile file(stream, 1);
    const Imath::Box2i dw = file.header().dataWindow();
    const int width = dw.max.x - dw.min.x + 1;
    const int height = dw.max.y - dw.min.y + 1;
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
