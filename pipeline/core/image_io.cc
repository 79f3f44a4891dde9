#include "pipeline/core/image_io.h"

#include <png.h>
#include <turbojpeg.h>
#include <zstd.h>

#include <algorithm>
#include <cmath>
#include <csetjmp>
#include <cstring>
#include <memory>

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
      layout.channels >= 1 && layout.channels <= 4 && ImageSizeAllowed(layout.width, layout.height)) {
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
  if (tjDecompressHeader3(tj, data, size, &width, &height, &subsampling, &colour_space) == 0 &&
      ImageSizeAllowed(width, height)) {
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

std::string EncodeJpeg(const cv::Mat& image, int quality) {
  if (image.empty() || image.dims != 2 || image.depth() != CV_8U || (image.channels() != 1 && image.channels() != 3))
    throw IoError("JPEG encoding failed: only 8-bit grey or BGR images are supported");
  const cv::Mat c = image.isContinuous() ? image : image.clone();
  tjhandle tj = tjInitCompress();
  if (tj == nullptr) throw IoError("JPEG encoding failed: cannot start the encoder");
  unsigned char* buffer = nullptr;
  unsigned long size = 0;
  const bool grey = c.channels() == 1;
  const int rc = tjCompress2(tj, c.data, c.cols, static_cast<int>(c.step[0]), c.rows, grey ? TJPF_GRAY : TJPF_BGR,
                             &buffer, &size, grey ? TJSAMP_GRAY : TJSAMP_420, std::clamp(quality, 1, 100), 0);
  std::string out;
  if (rc == 0) out.assign(reinterpret_cast<const char*>(buffer), size);
  const std::string error = rc == 0 ? "" : tjGetErrorStr2(tj);
  tjFree(buffer);
  tjDestroy(tj);
  if (rc != 0) throw IoError("JPEG encoding failed: " + error);
  return out;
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
// Version 1: the pixels as they are. Version 2 (8-bit, 3 channels; written before decode version 3):
// colour-difference planes with PNG-"Average" prediction, still read. Version 3 (8-bit, 3 channels):
// colour-difference planes with "Up" prediction (below).
constexpr uint32_t kBlobVersionRaw = 1;
constexpr uint32_t kBlobVersionAverage = 2;
constexpr uint32_t kBlobVersionUp = 3;
// Caps what a blob header may ask for before anything is allocated: 2^28 bytes of pixels (16k x 16k
// grey), far above any camera; bytes that claim more are not ours.
constexpr uint64_t kMaxBlobPixelsBytes = uint64_t{1} << 28;

struct BlobHeader {
  char magic[4];
  uint32_t version;
  int32_t rows, cols, type;
  uint64_t raw_size;
};

// One zstd context per thread for each direction, kept for the thread's life: a context costs an
// allocation and a table reset that, per call, would be a visible part of a 640x480 frame's cost.
ZSTD_CCtx* CompressionContext() {
  thread_local std::unique_ptr<ZSTD_CCtx, size_t (*)(ZSTD_CCtx*)> ctx(ZSTD_createCCtx(), ZSTD_freeCCtx);
  return ctx.get();
}
ZSTD_DCtx* DecompressionContext() {
  thread_local std::unique_ptr<ZSTD_DCtx, size_t (*)(ZSTD_DCtx*)> ctx(ZSTD_createDCtx(), ZSTD_freeDCtx);
  return ctx.get();
}

// zstd level 1 with a 2^10-entry match table instead of level 1's 2^13 for inputs this size: the
// cache's pixel planes are prediction residuals and sensor units, with few long repeats to find, so
// the smaller table costs about 1 % in size (measured on TUM and JPEG-decoded colour) and saves a
// quarter of the compression time. Decoding is unaffected.
constexpr int kZstdLevel = 1;
constexpr int kZstdHashLog = 10;

std::string Compress(const void* data, size_t size, size_t header_size) {
  ZSTD_CCtx* ctx = CompressionContext();
  ZSTD_CCtx_reset(ctx, ZSTD_reset_session_and_parameters);
  ZSTD_CCtx_setParameter(ctx, ZSTD_c_compressionLevel, kZstdLevel);
  ZSTD_CCtx_setParameter(ctx, ZSTD_c_hashLog, kZstdHashLog);
  std::string out(header_size + ZSTD_compressBound(size), '\0');
  const size_t n = ZSTD_compress2(ctx, out.data() + header_size, out.size() - header_size, data, size);
  if (ZSTD_isError(n)) throw IoError(std::string("zstd compression failed: ") + ZSTD_getErrorName(n));
  out.resize(header_size + n);
  return out;
}

// True when `compressed` is one zstd frame that records exactly `size` bytes of content: checked
// before the caller allocates for a header's claim, so a few damaged bytes cannot ask for gigabytes.
bool FrameHoldsExactly(std::string_view compressed, uint64_t size) {
  return ZSTD_getFrameContentSize(compressed.data(), compressed.size()) == size;
}

bool Decompress(std::string_view compressed, void* out, size_t size) {
  if (!FrameHoldsExactly(compressed, size)) return false;
  const size_t n = ZSTD_decompressDCtx(DecompressionContext(), out, size, compressed.data(), compressed.size());
  return !ZSTD_isError(n) && n == size;
}

// A per-thread scratch buffer of at least `size` bytes, contents undefined: the planes of one frame,
// reused from frame to frame instead of allocated (and zeroed) for every blob.
uint8_t* Scratch(size_t size) {
  thread_local std::unique_ptr<uint8_t[]> buffer;
  thread_local size_t capacity = 0;
  if (capacity < size) {
    buffer.reset(new uint8_t[size]);
    capacity = size;
  }
  return buffer.get();
}

// 8-bit BGR images as three planes: G, (B - G) mod 256 and (R - G) mod 256 (the colour differences
// vary less than the channels, as in the colour transform of lossless JPEG-LS, Weinberger et al.
// 2000), each pixel replaced by its difference from the pixel above (PNG's "Up" filter; the row
// above the first is taken as 0). Prediction errors of a natural image cluster around 0, which
// zstd's entropy stage codes in about half the bits of the pixels. "Up" is within 3 % of the
// "Average" predictor's size on TUM colour (smaller on JPEG-decoded colour), and both directions are
// one pass with no dependence along a row, so they vectorise: decoding costs about a quarter of a
// PNG decode. `planes` holds 3 * rows * cols bytes.
// One row each way, on planes: G, B, R in, errors out (or back). `above` holds the row above's
// G, B-G, R-G (three runs of `cols`), updated to this row's. Contiguous and restrict-qualified, so
// that the compiler vectorises them; the (de)interleaving of the BGR pixels is OpenCV's SIMD
// split / merge.
void EncodeUpRow(const uint8_t* __restrict g, const uint8_t* __restrict b, const uint8_t* __restrict r,
                 uint8_t* __restrict eg, uint8_t* __restrict eb, uint8_t* __restrict er, uint8_t* __restrict ag,
                 uint8_t* __restrict ab, uint8_t* __restrict ar, int cols) {
  for (int x = 0; x < cols; ++x) {
    const uint8_t db = static_cast<uint8_t>(b[x] - g[x]);
    const uint8_t dr = static_cast<uint8_t>(r[x] - g[x]);
    eg[x] = static_cast<uint8_t>(g[x] - ag[x]);
    eb[x] = static_cast<uint8_t>(db - ab[x]);
    er[x] = static_cast<uint8_t>(dr - ar[x]);
    ag[x] = g[x];
    ab[x] = db;
    ar[x] = dr;
  }
}

void DecodeUpRow(const uint8_t* __restrict eg, const uint8_t* __restrict eb, const uint8_t* __restrict er,
                 uint8_t* __restrict ag, uint8_t* __restrict ab, uint8_t* __restrict ar, uint8_t* __restrict g,
                 uint8_t* __restrict b, uint8_t* __restrict r, int cols) {
  for (int x = 0; x < cols; ++x) {
    const uint8_t gv = static_cast<uint8_t>(eg[x] + ag[x]);
    const uint8_t db = static_cast<uint8_t>(eb[x] + ab[x]);
    const uint8_t dr = static_cast<uint8_t>(er[x] + ar[x]);
    ag[x] = gv;
    ab[x] = db;
    ar[x] = dr;
    g[x] = gv;
    b[x] = static_cast<uint8_t>(db + gv);
    r[x] = static_cast<uint8_t>(dr + gv);
  }
}

void EncodeUpPlanes(const cv::Mat& m, uint8_t* planes) {
  const int rows = m.rows, cols = m.cols;
  const size_t n = static_cast<size_t>(rows) * static_cast<size_t>(cols);
  cv::Mat bgr[3];
  cv::split(m, bgr);
  std::vector<uint8_t> above(3 * static_cast<size_t>(cols), 0);  // the row above the first: 0
  for (int y = 0; y < rows; ++y) {
    uint8_t* eg = planes + static_cast<size_t>(y) * static_cast<size_t>(cols);
    EncodeUpRow(bgr[1].ptr<uint8_t>(y), bgr[0].ptr<uint8_t>(y), bgr[2].ptr<uint8_t>(y), eg, eg + n, eg + 2 * n,
                above.data(), above.data() + cols, above.data() + 2 * cols, cols);
  }
}

void DecodeUpPlanes(const uint8_t* planes, cv::Mat* m) {
  const int rows = m->rows, cols = m->cols;
  const size_t n = static_cast<size_t>(rows) * static_cast<size_t>(cols);
  cv::Mat bgr[3] = {cv::Mat(rows, cols, CV_8UC1), cv::Mat(rows, cols, CV_8UC1), cv::Mat(rows, cols, CV_8UC1)};
  std::vector<uint8_t> above(3 * static_cast<size_t>(cols), 0);
  for (int y = 0; y < rows; ++y) {
    const uint8_t* eg = planes + static_cast<size_t>(y) * static_cast<size_t>(cols);
    DecodeUpRow(eg, eg + n, eg + 2 * n, above.data(), above.data() + cols, above.data() + 2 * cols,
                bgr[1].ptr<uint8_t>(y), bgr[0].ptr<uint8_t>(y), bgr[2].ptr<uint8_t>(y), cols);
  }
  cv::merge(bgr, 3, *m);
}

// Version 2's predictor (PNG's "Average" of the values left and above; the left one alone on the
// first row, the one above alone in the first column, 0 at the first pixel), kept to read entries
// written before version 3.
inline uint8_t PredictAverage(const uint8_t* row, const uint8_t* up, int x) {
  if (up == nullptr) return x > 0 ? row[x - 1] : 0;
  if (x == 0) return up[0];
  return static_cast<uint8_t>((row[x - 1] + up[x]) >> 1);
}

void DecodeAveragePlanes(const uint8_t* err, cv::Mat* m) {
  const int rows = m->rows, cols = m->cols;
  const size_t n = static_cast<size_t>(rows) * static_cast<size_t>(cols);
  std::vector<uint8_t> planes(3 * n);
  for (int c = 0; c < 3; ++c) {
    uint8_t* plane = planes.data() + static_cast<size_t>(c) * n;
    const uint8_t* e = err + static_cast<size_t>(c) * n;
    for (int y = 0; y < rows; ++y) {
      uint8_t* row = plane + static_cast<size_t>(y) * static_cast<size_t>(cols);
      const uint8_t* up = y > 0 ? row - cols : nullptr;
      const uint8_t* in = e + static_cast<size_t>(y) * static_cast<size_t>(cols);
      for (int x = 0; x < cols; ++x) row[x] = static_cast<uint8_t>(in[x] + PredictAverage(row, up, x));
    }
  }
  const uint8_t* g = planes.data();
  const uint8_t* db = g + n;
  const uint8_t* dr = db + n;
  for (int y = 0; y < rows; ++y) {
    uint8_t* p = m->ptr<uint8_t>(y);
    const size_t o = static_cast<size_t>(y) * static_cast<size_t>(cols);
    for (int x = 0; x < cols; ++x) {
      p[3 * x] = static_cast<uint8_t>(db[o + x] + g[o + x]);
      p[3 * x + 1] = g[o + x];
      p[3 * x + 2] = static_cast<uint8_t>(dr[o + x] + g[o + x]);
    }
  }
}

}  // namespace

std::string EncodeImageBlob(const cv::Mat& image) {
  const cv::Mat m = image.isContinuous() ? image : image.clone();
  const size_t raw = m.total() * m.elemSize();
  BlobHeader h{};
  std::memcpy(h.magic, kBlobMagic, 4);
  h.rows = m.rows;
  h.cols = m.cols;
  h.type = m.type();
  h.raw_size = raw;
  std::string out;
  if (m.type() == CV_8UC3) {
    h.version = kBlobVersionUp;
    uint8_t* planes = Scratch(raw);
    EncodeUpPlanes(m, planes);
    out = Compress(planes, raw, sizeof(h));
  } else {
    h.version = kBlobVersionRaw;
    out = Compress(m.data, raw, sizeof(h));
  }
  std::memcpy(out.data(), &h, sizeof(h));
  return out;
}

cv::Mat DecodeImageBlob(std::string_view bytes) {
  BlobHeader h;
  if (bytes.size() < sizeof(h)) return {};
  std::memcpy(&h, bytes.data(), sizeof(h));
  if (std::memcmp(h.magic, kBlobMagic, 4) != 0 || h.rows < 0 || h.cols < 0 || h.raw_size > kMaxBlobPixelsBytes)
    return {};
  const bool predicted = h.version == kBlobVersionUp || h.version == kBlobVersionAverage;
  if (!predicted && h.version != kBlobVersionRaw) return {};
  if (predicted && h.type != CV_8UC3) return {};
  // Only what EncodeImageBlob writes: a valid OpenCV type of 1 to 4 channels, a size the decoders
  // accept, raw_size that size exactly and recorded by the zstd frame too, all before allocating.
  if (CV_MAT_TYPE(h.type) != h.type || CV_MAT_CN(h.type) > 4) return {};
  const uint64_t pixels = static_cast<uint64_t>(h.rows) * static_cast<uint64_t>(h.cols);
  if (pixels > 0 && !ImageSizeAllowed(h.cols, h.rows)) return {};
  if (pixels * CV_ELEM_SIZE(h.type) != h.raw_size) return {};
  if (!FrameHoldsExactly(bytes.substr(sizeof(h)), h.raw_size)) return {};
  cv::Mat m;
  try {
    m.create(h.rows, h.cols, h.type);
  } catch (const cv::Exception&) {
    return {};
  }
  if (m.total() * m.elemSize() != h.raw_size) return {};
  const std::string_view compressed = bytes.substr(sizeof(h));
  if (predicted) {
    uint8_t* planes = Scratch(h.raw_size);
    if (!Decompress(compressed, planes, h.raw_size)) return {};
    if (h.version == kBlobVersionUp)
      DecodeUpPlanes(planes, &m);
    else
      DecodeAveragePlanes(planes, &m);
  } else if (!Decompress(compressed, m.data, h.raw_size)) {
    return {};
  }
  return m;
}

namespace {

constexpr char kDepthMagic[4] = {'R', 'C', 'D', 'Z'};
constexpr uint32_t kDepthVersion = 1;
enum DepthMode : uint32_t { kQuantised = 0, kFloatPlanes = 1 };

struct DepthHeader {
  char magic[4];
  uint32_t version;
  int32_t rows, cols;
  uint32_t mode;
  float step;           // metres per sensor unit (kQuantised)
  uint32_t exceptions;  // pixels stored as they are (kQuantised)
  uint32_t reserved;
  uint64_t payload_size;  // bytes before compression
};

struct DepthException {
  uint32_t index;
  uint32_t bits;
};

uint32_t BitsOf(float v) {
  uint32_t b;
  std::memcpy(&b, &v, 4);
  return b;
}

// One row of depth as sensor units: out[x] = k where row[x] is exactly float(k) * step (k < 2^16),
// else 0; returns how many pixels are not such a unit. k comes from the float trick for the nearest
// integer: adding 1.5 * 2^23 to d / step leaves no fraction bits, so the sum's low mantissa bits
// hold d / step rounded to an integer (to even on ties, as std::nearbyint) whenever |d / step| <
// 2^22. Whatever the low 16 bits hold otherwise (NaN, out of range), the unit is kept only if
// rebuilding it gives d's bits back exactly (so -0 and NaN are never units). No branch and no float
// comparison in the loop: it vectorises.
size_t DepthUnitsRow(const float* __restrict row, uint16_t* __restrict out, int cols, float step) {
  constexpr float kRound = 12582912.0f;         // 1.5 * 2^23
  constexpr uint32_t kRoundBits = 0x4B400000u;  // its bits
  size_t misses = 0;
  for (int x = 0; x < cols; ++x) {
    const float d = row[x];
    const uint16_t unit = static_cast<uint16_t>(BitsOf(d / step + kRound) - kRoundBits);
    const bool exact = BitsOf(static_cast<float>(unit) * step) == BitsOf(d);
    out[x] = exact ? unit : 0;
    misses += exact ? 0 : 1;
  }
  return misses;
}

}  // namespace

float DepthStep(double units_per_metre) { return static_cast<float>(1.0 / units_per_metre); }

std::string EncodeDepthBlob(const cv::Mat& depth, double units_per_metre) {
  if (depth.type() != CV_32FC1) throw IoError("EncodeDepthBlob: expected a CV_32FC1 image");
  const size_t n = depth.total();
  DepthHeader h{};
  std::memcpy(h.magic, kDepthMagic, 4);
  h.version = kDepthVersion;
  h.rows = depth.rows;
  h.cols = depth.cols;
  // Sensor units: each pixel as the integer k of d = float(k) * step, which is how decoding a 16-bit
  // depth PNG makes it (and every depth the filter keeps is one of those). Pixels that are not such
  // a value (NaN, negative, interpolated) are listed with their bits, so the blob is always exact.
  const bool quantise = units_per_metre > 0 && std::isfinite(units_per_metre);
  std::string payload;
  bool quantised = false;
  if (quantise) {
    const float step = DepthStep(units_per_metre);
    h.step = step;
    // First pass, branch-free so that it vectorises: every pixel's unit, 0 where the pixel is not
    // one (its unit rebuilt does not give its bits back), and how many are not.
    payload.resize(n * sizeof(uint16_t));
    auto* units = reinterpret_cast<uint16_t*>(payload.data());
    size_t misses = 0;
    for (int y = 0; y < depth.rows; ++y)
      misses += DepthUnitsRow(depth.ptr<float>(y), units + static_cast<size_t>(y) * static_cast<size_t>(depth.cols),
                              depth.cols, step);
    // The pixels that are not whole units, listed with their bits (found again only when there are
    // any, and only while the list stays short enough to be worth it).
    if (misses <= n / 8) {
      quantised = true;
      h.exceptions = static_cast<uint32_t>(misses);
      payload.resize(n * sizeof(uint16_t) + misses * sizeof(DepthException));
      size_t j = 0;
      for (int y = 0; y < depth.rows && j < misses; ++y) {
        const float* row = depth.ptr<float>(y);
        const uint16_t* out = reinterpret_cast<const uint16_t*>(payload.data()) +
                              static_cast<size_t>(y) * static_cast<size_t>(depth.cols);
        for (int x = 0; x < depth.cols; ++x) {
          if (out[x] != 0 || BitsOf(row[x]) == 0) continue;  // a unit, or exactly +0 (unit 0)
          const DepthException e{
              static_cast<uint32_t>(y) * static_cast<uint32_t>(depth.cols) + static_cast<uint32_t>(x), BitsOf(row[x])};
          std::memcpy(payload.data() + n * sizeof(uint16_t) + j * sizeof(DepthException), &e, sizeof(e));
          ++j;
        }
      }
      if (j != misses) throw IoError("EncodeDepthBlob: inconsistent exception count");
    }
  }
  if (quantised) {
    h.mode = kQuantised;
  } else {
    // Anything else (metric float depth from an EXR, undistorted by interpolation): the four bytes
    // of each float in four planes, whose high bytes (sign, exponent) repeat and compress well.
    h.mode = kFloatPlanes;
    h.step = 0;
    h.exceptions = 0;
    payload.assign(n * 4, '\0');
    for (int y = 0; y < depth.rows; ++y) {
      const float* row = depth.ptr<float>(y);
      for (int x = 0; x < depth.cols; ++x) {
        const size_t i = static_cast<size_t>(y) * static_cast<size_t>(depth.cols) + static_cast<size_t>(x);
        const uint32_t b = BitsOf(row[x]);
        for (int j = 0; j < 4; ++j) payload[static_cast<size_t>(j) * n + i] = static_cast<char>((b >> (8 * j)) & 0xff);
      }
    }
  }
  h.payload_size = payload.size();
  std::string out = Compress(payload.data(), payload.size(), sizeof(h));
  std::memcpy(out.data(), &h, sizeof(h));
  return out;
}

bool DecodeDepthBlob(std::string_view bytes, cv::Mat* depth, std::string* error) {
  auto fail = [&](const std::string& why) {
    if (error != nullptr) *error = why;
    return false;
  };
  DepthHeader h;
  if (bytes.size() < sizeof(h)) return fail("too short for a depth blob header");
  std::memcpy(&h, bytes.data(), sizeof(h));
  if (std::memcmp(h.magic, kDepthMagic, 4) != 0) return fail("not a depth blob (bad magic)");
  if (h.version != kDepthVersion) return fail("depth blob version " + std::to_string(h.version) + " is unknown");
  if (h.rows < 0 || h.cols < 0) return fail("negative image size");
  const uint64_t n = static_cast<uint64_t>(h.rows) * static_cast<uint64_t>(h.cols);
  if (n > 0 && !ImageSizeAllowed(h.cols, h.rows)) return fail("image size out of range");
  uint64_t expected = 0;
  if (h.mode == kQuantised) {
    if (h.exceptions > n) return fail("more exceptions than pixels");
    if (!(h.step > 0) || !std::isfinite(h.step)) return fail("bad depth step");
    expected = n * sizeof(uint16_t) + uint64_t{h.exceptions} * sizeof(DepthException);
  } else if (h.mode == kFloatPlanes) {
    expected = n * 4;
  } else {
    return fail("unknown depth blob mode " + std::to_string(h.mode));
  }
  if (h.payload_size != expected) return fail("payload size does not match the image size");
  if (!FrameHoldsExactly(bytes.substr(sizeof(h)), expected)) return fail("compressed pixels are damaged or truncated");
  std::vector<char> payload(expected);
  if (!Decompress(bytes.substr(sizeof(h)), payload.data(), payload.size()))
    return fail("compressed pixels are damaged or truncated");
  cv::Mat out(h.rows, h.cols, CV_32FC1);
  if (h.mode == kQuantised) {
    const auto* units = reinterpret_cast<const uint16_t*>(payload.data());
    float* d = out.ptr<float>(0);
    for (uint64_t i = 0; i < n; ++i) d[i] = static_cast<float>(units[i]) * h.step;
    for (uint32_t j = 0; j < h.exceptions; ++j) {
      DepthException e;
      std::memcpy(&e, payload.data() + n * sizeof(uint16_t) + j * sizeof(DepthException), sizeof(e));
      if (e.index >= n) return fail("exception pixel out of the image");
      std::memcpy(d + e.index, &e.bits, 4);
    }
  } else {
    float* d = out.ptr<float>(0);
    for (uint64_t i = 0; i < n; ++i) {
      uint32_t b = 0;
      for (int j = 0; j < 4; ++j) b |= static_cast<uint32_t>(static_cast<uint8_t>(payload[j * n + i])) << (8 * j);
      std::memcpy(d + i, &b, 4);
    }
  }
  *depth = out;
  return true;
}

}  // namespace recon
