#include "pipeline/core/image_io.h"

#include <png.h>
#include <turbojpeg.h>
#include <zstd.h>

#include <algorithm>
#include <csetjmp>
#include <cstring>

#include <vector>

#include "pipeline/core/error.h"

namespace recon {

// PNG and JPEG go through libpng and libjpeg-turbo directly rather than OpenCV's imgcodecs, which
// on Debian pulls in GDAL and ~110 more shared libraries: loading them took 0.2 s of every recon
// invocation. The decoded pixels are OpenCV's (IMREAD_UNCHANGED): tests/core/image_io_test.cc compares
// both on the TUM data and on every PNG layout.
namespace {

// libpng reports errors by longjmp: the functions that call it between setjmp and return hold
// only trivially destructible locals.
struct PngSource {
  const unsigned char* data;
  size_t size, pos;
};

void PngRead(png_structp png, png_bytep out, size_t n) {
  auto* src = static_cast<PngSource*>(png_get_io_ptr(png));
  if (n > src->size - src->pos) png_error(png, "truncated");
  std::memcpy(out, src->data + src->pos, n);
  src->pos += n;
}

void PngQuiet(png_structp, png_const_charp) {}
// The caller reports a failure in its own words (naming the file): libpng's are not printed.
[[noreturn]] void PngFail(png_structp png, png_const_charp) { png_longjmp(png, 1); }

struct PngLayout {
  png_uint_32 width = 0, height = 0;
  int channels = 0, bit_depth = 0;
};

// Reads the header and sets the transforms of OpenCV's IMREAD_UNCHANGED: palette and low-bit grey
// expanded to 8 bits, transparency to an alpha channel, grey + alpha to BGRA, colour in BGR order,
// 16-bit samples in host (little-endian) order, no gamma or colour-space conversion.
bool PngReadHeader(png_structp png, png_infop info, PngSource* src, PngLayout* layout) {
  if (setjmp(png_jmpbuf(png))) return false;
  png_set_read_fn(png, src, PngRead);
  png_read_info(png, info);
  int bit_depth = 0, colour_type = 0;
  png_get_IHDR(png, info, &layout->width, &layout->height, &bit_depth, &colour_type, nullptr, nullptr, nullptr);
  const bool transparency = png_get_valid(png, info, PNG_INFO_tRNS) != 0;
  if (colour_type == PNG_COLOR_TYPE_PALETTE) png_set_palette_to_rgb(png);
  if (colour_type == PNG_COLOR_TYPE_GRAY && bit_depth < 8) png_set_expand_gray_1_2_4_to_8(png);
  if (transparency) png_set_tRNS_to_alpha(png);
  const bool alpha = (colour_type & PNG_COLOR_MASK_ALPHA) != 0 || transparency;
  if (alpha && (colour_type & PNG_COLOR_MASK_COLOR) == 0) png_set_gray_to_rgb(png);
  if (bit_depth == 16) png_set_swap(png);
  png_set_bgr(png);
  png_set_interlace_handling(png);
  png_read_update_info(png, info);
  layout->channels = png_get_channels(png, info);
  layout->bit_depth = png_get_bit_depth(png, info);
  return true;
}

bool PngReadRows(png_structp png, png_infop info, png_bytepp rows) {
  if (setjmp(png_jmpbuf(png))) return false;
  png_read_image(png, rows);
  png_read_end(png, nullptr);
  return true;
}

cv::Mat DecodePng(std::string_view bytes) {
  png_structp png = png_create_read_struct(PNG_LIBPNG_VER_STRING, nullptr, PngFail, PngQuiet);
  if (png == nullptr) return {};
  png_infop info = png_create_info_struct(png);
  if (info == nullptr) {
    png_destroy_read_struct(&png, nullptr, nullptr);
    return {};
  }
  PngSource src{reinterpret_cast<const unsigned char*>(bytes.data()), bytes.size(), 0};
  PngLayout layout;
  cv::Mat out;
  if (PngReadHeader(png, info, &src, &layout) && (layout.bit_depth == 8 || layout.bit_depth == 16) &&
      layout.channels >= 1 && layout.channels <= 4 && layout.width > 0 && layout.height > 0 &&
      layout.width < (1u << 15) && layout.height < (1u << 15)) {
    out.create(static_cast<int>(layout.height), static_cast<int>(layout.width),
               CV_MAKETYPE(layout.bit_depth == 16 ? CV_16U : CV_8U, layout.channels));
    std::vector<png_bytep> rows(layout.height);
    for (png_uint_32 r = 0; r < layout.height; ++r) rows[r] = out.ptr<png_byte>(static_cast<int>(r));
    if (!PngReadRows(png, info, rows.data())) out.release();
  }
  png_destroy_read_struct(&png, &info, nullptr);
  return out;
}

cv::Mat DecodeJpeg(std::string_view bytes) {
  tjhandle tj = tjInitDecompress();
  if (tj == nullptr) return {};
  auto* data = reinterpret_cast<const unsigned char*>(bytes.data());
  const auto size = static_cast<unsigned long>(bytes.size());
  int width = 0, height = 0, subsampling = 0, colour_space = 0;
  cv::Mat out;
  if (tjDecompressHeader3(tj, data, size, &width, &height, &subsampling, &colour_space) == 0 && width > 0 &&
      height > 0) {
    // Grey JPEGs stay one channel, as with IMREAD_UNCHANGED; default (accurate) IDCT and upsampling.
    const bool grey = colour_space == TJCS_GRAY;
    out.create(height, width, grey ? CV_8UC1 : CV_8UC3);
    if (tjDecompress2(tj, data, size, out.data, width, static_cast<int>(out.step[0]), height,
                      grey ? TJPF_GRAY : TJPF_BGR, 0) != 0)
      out.release();
  }
  tjDestroy(tj);
  return out;
}

void PngWrite(png_structp png, png_bytep data, size_t n) {
  static_cast<std::string*>(png_get_io_ptr(png))->append(reinterpret_cast<const char*>(data), n);
}

void PngFlush(png_structp) {}

bool PngWriteImage(png_structp png, png_infop info, std::string* out, int width, int height, int bit_depth,
                   int colour_type, int level, png_bytepp rows) {
  if (setjmp(png_jmpbuf(png))) return false;
  png_set_write_fn(png, out, PngWrite, PngFlush);
  png_set_compression_level(png, level);
  // Fast levels: the SUB filter alone (adaptive filtering costs more than it saves there).
  if (level <= 3) png_set_filter(png, PNG_FILTER_TYPE_BASE, PNG_FILTER_SUB);
  png_set_IHDR(png, info, static_cast<png_uint_32>(width), static_cast<png_uint_32>(height), bit_depth, colour_type,
               PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_write_info(png, info);
  if (colour_type & PNG_COLOR_MASK_COLOR) png_set_bgr(png);
  if (bit_depth == 16) png_set_swap(png);
  png_write_image(png, rows);
  png_write_end(png, info);
  return true;
}

}  // namespace

cv::Mat DecodeImage(std::string_view bytes) {
  if (bytes.size() >= 8 && std::memcmp(bytes.data(), "\x89PNG\r\n\x1a\n", 8) == 0) return DecodePng(bytes);
  if (bytes.size() >= 3 && std::memcmp(bytes.data(), "\xff\xd8\xff", 3) == 0) return DecodeJpeg(bytes);
  return {};
}

std::string EncodePng(const cv::Mat& image, int level) {
  if (image.empty() || image.dims != 2) throw IoError("PNG encoding failed: empty image");
  if (image.depth() != CV_8U && image.depth() != CV_16U)
    throw IoError("PNG encoding failed: only 8- and 16-bit images are supported");
  static constexpr int kColourType[] = {0, PNG_COLOR_TYPE_GRAY, PNG_COLOR_TYPE_GRAY_ALPHA, PNG_COLOR_TYPE_RGB,
                                        PNG_COLOR_TYPE_RGB_ALPHA};
  const int channels = image.channels();
  if (channels < 1 || channels > 4) throw IoError("PNG encoding failed: 1 to 4 channels supported");
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, PngFail, PngQuiet);
  png_infop info = png != nullptr ? png_create_info_struct(png) : nullptr;
  if (info == nullptr) {
    png_destroy_write_struct(&png, nullptr);
    throw IoError("PNG encoding failed: out of memory");
  }
  std::vector<png_bytep> rows(static_cast<size_t>(image.rows));
  for (int r = 0; r < image.rows; ++r) rows[static_cast<size_t>(r)] = const_cast<png_bytep>(image.ptr<png_byte>(r));
  std::string out;
  out.reserve(image.total() * image.elemSize() / 2 + 1024);
  const bool ok = PngWriteImage(png, info, &out, image.cols, image.rows, image.depth() == CV_16U ? 16 : 8,
                                kColourType[channels], std::clamp(level, 0, 9), rows.data());
  png_destroy_write_struct(&png, &info);
  if (!ok) throw IoError("PNG encoding failed");
  return out;
}

namespace {

constexpr char kBlobMagic[4] = {'R', 'C', 'I', 'M'};
constexpr uint32_t kBlobVersion = 1;

struct BlobHeader {
  char magic[4];
  uint32_t version;
  int32_t rows, cols, type;
  uint64_t raw_size;
};

}  // namespace

std::string EncodeImageBlob(const cv::Mat& image) {
  const cv::Mat m = image.isContinuous() ? image : image.clone();
  const size_t raw = m.total() * m.elemSize();
  BlobHeader h{};
  std::memcpy(h.magic, kBlobMagic, 4);
  h.version = kBlobVersion;
  h.rows = m.rows;
  h.cols = m.cols;
  h.type = m.type();
  h.raw_size = raw;
  std::string out(sizeof(h) + ZSTD_compressBound(raw), '\0');
  std::memcpy(out.data(), &h, sizeof(h));
  const size_t n = ZSTD_compress(out.data() + sizeof(h), out.size() - sizeof(h), m.data, raw, 1);
  if (ZSTD_isError(n)) throw IoError(std::string("zstd compression failed: ") + ZSTD_getErrorName(n));
  out.resize(sizeof(h) + n);
  return out;
}

cv::Mat DecodeImageBlob(std::string_view bytes) {
  BlobHeader h;
  if (bytes.size() < sizeof(h)) return {};
  std::memcpy(&h, bytes.data(), sizeof(h));
  if (std::memcmp(h.magic, kBlobMagic, 4) != 0 || h.version != kBlobVersion || h.rows < 0 || h.cols < 0) return {};
  cv::Mat m;
  try {
    m.create(h.rows, h.cols, h.type);
  } catch (const cv::Exception&) {
    return {};
  }
  if (m.total() * m.elemSize() != h.raw_size) return {};
  const size_t n = ZSTD_decompress(m.data, h.raw_size, bytes.data() + sizeof(h), bytes.size() - sizeof(h));
  if (ZSTD_isError(n) || n != h.raw_size) return {};
  return m;
}

}  // namespace recon
