// OpenEXR stays inside this file (STYLE.md: heavy libraries behind one writer).
#include <OpenEXR/ImfChannelList.h>
#include <OpenEXR/ImfFrameBuffer.h>
#include <OpenEXR/ImfHeader.h>
#include <OpenEXR/ImfIO.h>
#include <OpenEXR/ImfOutputFile.h>
#include <OpenEXR/openexr.h>

#include <fmt/format.h>

#include <algorithm>
#include <cstdint>
#include <cstring>

#include "pipeline/core/error.h"
#include "pipeline/core/image_io.h"

namespace recon {
namespace {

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

namespace {

// The bytes OpenEXRCore reads from: a span of memory.
int64_t ReadMemory(exr_const_context_t, void* user, void* buffer, uint64_t size, uint64_t offset,
                   exr_stream_error_func_ptr_t) {
  const std::string_view& bytes = *static_cast<const std::string_view*>(user);
  if (offset >= bytes.size()) return 0;
  const uint64_t n = std::min<uint64_t>(size, bytes.size() - offset);
  std::memcpy(buffer, bytes.data() + offset, n);
  return static_cast<int64_t>(n);
}

int64_t MemorySize(exr_const_context_t, void* user) {
  return static_cast<int64_t>(static_cast<const std::string_view*>(user)->size());
}

void QuietErrors(exr_const_context_t, exr_result_t, const char*) {}

// The scan lines of one channel through OpenEXRCore, which checks every chunk's decompressed size
// against what the header implies (OpenEXR 3.1's C++ reader does not: a run-length chunk that
// unpacks short made it read past its buffer, found by the exr fuzz harness).
bool DecodeScanlinesWithCore(exr_context_t ctx, const exr_attr_box2i_t& dw, const char* name, cv::Mat* out,
                             std::string* error) {
  int32_t lines = 0;
  exr_result_t rv = exr_get_scanlines_per_chunk(ctx, 0, &lines);
  if (rv != EXR_ERR_SUCCESS || lines < 1) {
    *error = std::string("EXR scan lines per chunk: ") + exr_get_default_error_message(rv);
    return false;
  }
  const int width = out->cols;
  for (int64_t y = dw.min.y; y <= dw.max.y; y += lines) {
    exr_chunk_info_t chunk;
    rv = exr_read_scanline_chunk_info(ctx, 0, static_cast<int>(y), &chunk);
    if (rv != EXR_ERR_SUCCESS) {
      *error = fmt::format("EXR scan line {}: {}", y, exr_get_default_error_message(rv));
      return false;
    }
    exr_decode_pipeline_t decoder = EXR_DECODE_PIPELINE_INITIALIZER;
    rv = exr_decoding_initialize(ctx, 0, &chunk, &decoder);
    if (rv == EXR_ERR_SUCCESS) {
      const int64_t first = int64_t{chunk.start_y} - dw.min.y;
      bool found = false;
      for (int16_t c = 0; c < decoder.channel_count; ++c) {
        exr_coding_channel_info_t& ch = decoder.channels[c];
        ch.decode_to_ptr = nullptr;
        if (std::strcmp(ch.channel_name, name) != 0) continue;
        if (first < 0 || first + ch.height > out->rows || ch.width != width) break;
        ch.decode_to_ptr = reinterpret_cast<uint8_t*>(out->ptr<float>(static_cast<int>(first)));
        ch.user_pixel_stride = sizeof(float);
        ch.user_line_stride = static_cast<int32_t>(sizeof(float) * static_cast<size_t>(width));
        ch.user_bytes_per_element = sizeof(float);
        ch.user_data_type = EXR_PIXEL_FLOAT;
        found = true;
      }
      if (!found) {
        exr_decoding_destroy(ctx, &decoder);
        *error = fmt::format("EXR scan line {}: channel {} does not cover the chunk", y, name);
        return false;
      }
      rv = exr_decoding_choose_default_routines(ctx, 0, &decoder);
      if (rv == EXR_ERR_SUCCESS) rv = exr_decoding_run(ctx, 0, &decoder);
    }
    exr_decoding_destroy(ctx, &decoder);
    if (rv != EXR_ERR_SUCCESS) {
      *error = fmt::format("EXR scan line {}: {}", y, exr_get_default_error_message(rv));
      return false;
    }
  }
  return true;
}

}  // namespace

bool DecodeDepthExrWithOpenExr(std::string_view bytes, cv::Mat* depth, std::string* error) {
  exr_context_initializer_t init = EXR_DEFAULT_CONTEXT_INITIALIZER;
  init.user_data = &bytes;
  init.read_fn = &ReadMemory;
  init.size_fn = &MemorySize;
  init.error_handler_fn = &QuietErrors;
  exr_context_t ctx = nullptr;
  exr_result_t rv = exr_start_read(&ctx, "depth.exr", &init);
  if (rv != EXR_ERR_SUCCESS) {
    *error = std::string("not a readable EXR: ") + exr_get_default_error_message(rv);
    exr_finish(&ctx);
    return false;
  }
  const auto fail = [&](std::string why) {
    *error = std::move(why);
    exr_finish(&ctx);
    return false;
  };
  exr_storage_t storage;
  exr_attr_box2i_t dw;
  const exr_attr_chlist_t* channels = nullptr;
  if (exr_get_storage(ctx, 0, &storage) != EXR_ERR_SUCCESS || exr_get_data_window(ctx, 0, &dw) != EXR_ERR_SUCCESS ||
      exr_get_channels(ctx, 0, &channels) != EXR_ERR_SUCCESS || channels == nullptr)
    return fail("EXR header lacks its storage type, data window or channels");
  if (storage != EXR_STORAGE_SCANLINE) return fail("EXR is tiled or deep: recon reads scan-line depth images");
  const int64_t wide = int64_t{dw.max.x} - dw.min.x + 1, high = int64_t{dw.max.y} - dw.min.y + 1;
  if (!ImageSizeAllowed(wide, high)) return fail(fmt::format("EXR data window {} x {} is not a size recon decodes", wide, high));
  const exr_attr_chlist_entry_t* chosen = nullptr;
  for (const char* candidate : {"Z", "Y", "R", "depth", "D"}) {
    for (int k = 0; k < channels->num_channels && chosen == nullptr; ++k)
      if (std::strcmp(channels->entries[k].name.str, candidate) == 0) chosen = &channels->entries[k];
    if (chosen != nullptr) break;
  }
  if (chosen == nullptr) {
    if (channels->num_channels != 1) return fail("EXR has no Z/Y/R/depth channel and more than one channel");
    chosen = &channels->entries[0];
  }
  if (chosen->x_sampling != 1 || chosen->y_sampling != 1)
    return fail(fmt::format("EXR channel {} is subsampled ({} x {}): depth needs every pixel", chosen->name.str,
                            chosen->x_sampling, chosen->y_sampling));
  cv::Mat out(static_cast<int>(high), static_cast<int>(wide), CV_32FC1);
  const std::string name = chosen->name.str;
  if (!DecodeScanlinesWithCore(ctx, dw, name.c_str(), &out, error)) {
    exr_finish(&ctx);
    return false;
  }
  exr_finish(&ctx);
  *depth = out;
  return true;
}

}  // namespace recon
