#include "pipeline/core/image_io.h"

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <limits>
#include <string>
#include <vector>

#include "pipeline/core/compress.h"
#include "pipeline/core/error.h"
#include "pipeline/core/fs.h"
#include "tests/core/decode_compare.h"
#include "tests/support/test_support.h"

namespace recon {
namespace {

using test::ExpectSameAsOpenCv;

TEST(ImageIoTest, DecodesTheTumImagesExactlyAsOpenCv) {
  const test::DecodedCounts n = test::ExpectSessionImagesSameAsOpenCv(
      {test::SampleDataDir() / "rgbd_dataset_freiburg1_desk_9frames",
       test::SampleDataDir() / "rgbd_dataset_freiburg3_cabinet_keyframes"},
      1);
  EXPECT_GE(n.png, 9u + 9u + 58u);  // desk's colour and depth, cabinet's depth: every file
  EXPECT_GE(n.jpeg, 58u);           // fr3/cabinet's colour
}

TEST(ImageIoTest, DecodesEveryPngLayoutAndJpegExactlyAsOpenCv) {
  cv::RNG rng(7);
  for (int type : {CV_8UC1, CV_8UC3, CV_8UC4, CV_16UC1, CV_16UC3, CV_16UC4}) {
    cv::Mat img(37, 53, type);
    rng.fill(img, cv::RNG::UNIFORM, 0, CV_MAT_DEPTH(type) == CV_16U ? 65536 : 256);
    std::vector<uchar> buf;
    ASSERT_TRUE(cv::imencode(".png", img, buf));
    const std::string bytes(buf.begin(), buf.end());
    ExpectSameAsOpenCv(bytes, "png type " + std::to_string(type));
    EXPECT_EQ(cv::norm(DecodeImage(bytes), img, cv::NORM_INF), 0.0) << type;
    // And our encoder's output reads back in OpenCV as the same pixels.
    const std::string ours = EncodePng(img, 1);
    const cv::Mat back = cv::imdecode(cv::Mat(1, static_cast<int>(ours.size()), CV_8UC1, const_cast<char*>(ours.data())),
                                      cv::IMREAD_UNCHANGED);
    ASSERT_EQ(back.type(), type);
    EXPECT_EQ(cv::norm(back, img, cv::NORM_INF), 0.0) << type;
  }
  // 1-bit grey (expanded to 8 bits), interlaced, and grey / colour JPEG.
  cv::Mat bilevel(20, 30, CV_8UC1);
  rng.fill(bilevel, cv::RNG::UNIFORM, 0, 2);
  bilevel *= 255;
  std::vector<uchar> buf;
  ASSERT_TRUE(cv::imencode(".png", bilevel, buf, {cv::IMWRITE_PNG_BILEVEL, 1}));
  ExpectSameAsOpenCv(std::string(buf.begin(), buf.end()), "1-bit png");
  for (int type : {CV_8UC1, CV_8UC3}) {
    cv::Mat img(48, 64, type);
    rng.fill(img, cv::RNG::UNIFORM, 0, 256);
    cv::GaussianBlur(img, img, cv::Size(5, 5), 2);
    ASSERT_TRUE(cv::imencode(".jpg", img, buf, {cv::IMWRITE_JPEG_QUALITY, 90}));
    ExpectSameAsOpenCv(std::string(buf.begin(), buf.end()), "jpeg type " + std::to_string(type));
  }
  EXPECT_TRUE(DecodeImage(std::string("\x89PNG\r\n\x1a\n", 8) + "broken").empty());
  EXPECT_TRUE(DecodeImage("\xff\xd8\xff broken").empty());
}

TEST(ImageIoTest, DepthExrRoundTripsBitExactlyAndDeterministically) {
  cv::Mat depth(48, 64, CV_32FC1);
  for (int y = 0; y < depth.rows; ++y)
    for (int x = 0; x < depth.cols; ++x) depth.at<float>(y, x) = (x + y) % 7 == 0 ? 0.0f : 0.5f + 0.0137f * x * y;
  depth.at<float>(3, 3) = std::nanf("");
  const std::string a = EncodeDepthExr(depth);
  const std::string b = EncodeDepthExr(depth.clone());
  EXPECT_EQ(a, b);
  cv::Mat back;
  std::string error;
  ASSERT_TRUE(DecodeDepthExr(a, &back, &error)) << error;
  ASSERT_EQ(back.size(), depth.size());
  for (int y = 0; y < depth.rows; ++y)
    for (int x = 0; x < depth.cols; ++x) {
      const float u = depth.at<float>(y, x), v = back.at<float>(y, x);
      if (std::isnan(u)) EXPECT_TRUE(std::isnan(v));
      else EXPECT_EQ(u, v);
    }
}

// The fast path for our own EXR layout gives OpenEXR's pixels bit for bit; other layouts (ZIP) go
// through OpenEXR; damaged bytes never crash it.
TEST(ImageIoTest, OwnExrFastPathMatchesOpenExr) {
  cv::RNG rng(3);
  for (const cv::Size size : {cv::Size(640, 480), cv::Size(1, 1), cv::Size(37, 5)}) {
    cv::Mat depth(size, CV_32FC1);
    rng.fill(depth, cv::RNG::UNIFORM, 0.0, 5.0);
    depth.at<float>(0, 0) = std::nanf("");
    if (depth.total() > 2) depth.at<float>(size.height - 1, size.width - 1) = 0.0f;
    for (bool compress : {false, true}) {
      const std::string bytes = EncodeDepthExr(depth, compress);
      cv::Mat fast, reference;
      std::string error;
      ASSERT_TRUE(DecodeDepthExr(bytes, &fast, &error)) << error;
      ASSERT_TRUE(DecodeDepthExrWithOpenExr(bytes, &reference, &error)) << error;
      ASSERT_EQ(fast.size(), reference.size());
      ASSERT_EQ(fast.type(), CV_32FC1);
      EXPECT_EQ(std::memcmp(fast.data, reference.data, fast.total() * sizeof(float)), 0) << size << " zip " << compress;
    }
  }
  // Damage: flipped bytes and truncations anywhere either fail with a reason or give an image of the
  // declared size; they never crash or read out of bounds (ASan/valgrind runs would say).
  cv::Mat depth(48, 64, CV_32FC1, cv::Scalar(1.5f));
  const std::string good = EncodeDepthExr(depth);
  for (int trial = 0; trial < 400; ++trial) {
    std::string bad = good;
    const size_t at = static_cast<size_t>(rng.uniform(0, static_cast<int>(bad.size())));
    if (trial % 2 == 0) bad[at] = static_cast<char>(bad[at] ^ (1 << rng.uniform(0, 8)));
    else bad.resize(at);
    cv::Mat out;
    std::string error;
    if (DecodeDepthExr(bad, &out, &error)) EXPECT_EQ(out.type(), CV_32FC1);
    else EXPECT_FALSE(error.empty());
  }
}

TEST(ImageIoTest, TruncatedExrIsAnErrorNotACrash) {
  cv::Mat depth(32, 32, CV_32FC1, cv::Scalar(1.0f));
  const std::string a = EncodeDepthExr(depth);
  cv::Mat back;
  std::string error;
  EXPECT_FALSE(DecodeDepthExr(a.substr(0, a.size() / 2), &back, &error));
  EXPECT_FALSE(error.empty());
  EXPECT_FALSE(DecodeDepthExr("not an exr", &back, &error));
}

TEST(ImageIoTest, PngRoundTrip16Bit) {
  cv::Mat img(10, 12, CV_16UC1);
  for (int i = 0; i < img.rows * img.cols; ++i) img.at<uint16_t>(i) = static_cast<uint16_t>(i * 311);
  const cv::Mat back = DecodeImage(EncodePng(img, 1));
  ASSERT_EQ(back.type(), CV_16UC1);
  EXPECT_EQ(cv::norm(img, back, cv::NORM_INF), 0.0);
  EXPECT_TRUE(DecodeImage("garbage").empty());
}

// JPEG encoding (recon overlay's .jpg): what OpenCV decodes is the image within JPEG's loss, colour
// and grey, and what cannot be JPEG is refused.
TEST(ImageIoTest, JpegEncodesColourAndGreyWithinTheLoss) {
  cv::Mat colour(48, 64, CV_8UC3), grey(48, 64, CV_8UC1);
  for (int r = 0; r < colour.rows; ++r)
    for (int c = 0; c < colour.cols; ++c) {
      colour.at<cv::Vec3b>(r, c) = cv::Vec3b(static_cast<uchar>(4 * c), static_cast<uchar>(5 * r), 128);
      grey.at<uchar>(r, c) = static_cast<uchar>(2 * r + 3 * c);
    }
  for (const cv::Mat& img : {colour, grey}) {
    const std::string bytes = EncodeJpeg(img, 95);
    const std::vector<uchar> buffer(bytes.begin(), bytes.end());
    const cv::Mat back = cv::imdecode(buffer, cv::IMREAD_UNCHANGED);
    ASSERT_EQ(back.type(), img.type());
    ASSERT_EQ(back.size(), img.size());
    cv::Mat diff;
    cv::absdiff(img, back, diff);
    EXPECT_LT(cv::mean(diff)[0], 3.0);
  }
  EXPECT_THROW(EncodeJpeg(cv::Mat(4, 4, CV_16UC1, cv::Scalar(1)), 90), IoError);
  EXPECT_THROW(EncodeJpeg(cv::Mat(), 90), IoError);
}

}  // namespace
}  // namespace recon

namespace recon {
namespace {

TEST(ImageIoTest, ImageBlobRoundTripsAndRejectsDamage) {
  cv::Mat img(37, 53, CV_8UC3);
  cv::randu(img, cv::Scalar::all(0), cv::Scalar::all(255));
  const std::string blob = EncodeImageBlob(img);
  EXPECT_EQ(blob, EncodeImageBlob(img.clone()));
  const cv::Mat back = DecodeImageBlob(blob);
  ASSERT_EQ(back.type(), CV_8UC3);
  EXPECT_EQ(cv::norm(img, back, cv::NORM_INF), 0.0);
  EXPECT_TRUE(DecodeImageBlob(blob.substr(0, blob.size() - 10)).empty());
  EXPECT_TRUE(DecodeImageBlob("RCIM").empty());
  const cv::Mat roi = img(cv::Rect(3, 4, 20, 10));  // non-contiguous input
  EXPECT_EQ(cv::norm(roi, DecodeImageBlob(EncodeImageBlob(roi)), cv::NORM_INF), 0.0);
}

// Bitwise equality of two float images (NaN equal to NaN, -0 unequal to +0).
bool SameBits(const cv::Mat& a, const cv::Mat& b) {
  if (a.size() != b.size() || a.type() != b.type()) return false;
  for (int y = 0; y < a.rows; ++y)
    if (std::memcmp(a.ptr(y), b.ptr(y), a.cols * a.elemSize()) != 0) return false;
  return true;
}

TEST(ImageIoTest, ColourBlobOfRealFramesIsExactAndSmaller) {
  // The predicted planes on real camera images: exact, and smaller than zstd on the raw pixels.
  const auto dir = test::SampleDataDir() / "rgbd_dataset_freiburg1_desk_9frames" / "rgb";
  size_t files = 0;
  for (const auto& f : std::filesystem::directory_iterator(dir)) {
    const cv::Mat img = DecodeImage(test::ReadFileOrDie(f.path()));
    ASSERT_EQ(img.type(), CV_8UC3) << f.path();
    const std::string blob = EncodeImageBlob(img);
    const cv::Mat back = DecodeImageBlob(blob);
    ASSERT_EQ(back.type(), CV_8UC3);
    EXPECT_EQ(cv::norm(img, back, cv::NORM_INF), 0.0) << f.path();
    // The same bytes as one grey plane take the raw path (zstd on the pixels as they are).
    const size_t raw_zstd = EncodeImageBlob(img.reshape(1)).size();
    EXPECT_LT(blob.size() * 5, raw_zstd * 4) << f.path();  // at least a fifth smaller
    ++files;
  }
  EXPECT_EQ(files, 9u);
  // Other layouts keep the raw pixels (version 1) and also round-trip.
  cv::Mat grey(11, 17, CV_16UC1);
  cv::randu(grey, cv::Scalar::all(0), cv::Scalar::all(65535));
  EXPECT_EQ(cv::norm(grey, DecodeImageBlob(EncodeImageBlob(grey)), cv::NORM_INF), 0.0);
  cv::Mat one_row(1, 5, CV_8UC3, cv::Scalar(255, 0, 7)), one_col(6, 1, CV_8UC3, cv::Scalar(0, 255, 1));
  EXPECT_EQ(cv::norm(one_row, DecodeImageBlob(EncodeImageBlob(one_row)), cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(one_col, DecodeImageBlob(EncodeImageBlob(one_col)), cv::NORM_INF), 0.0);
}

// Entries written before decode version 3 hold version-2 colour blobs (colour differences with
// PNG-"Average" prediction): still read. The blob is built here from the documented layout, with
// the predictor written out independently of the library's.
TEST(ImageIoTest, ColourBlobVersion2IsStillRead) {
  cv::Mat img(7, 9, CV_8UC3);
  cv::randu(img, cv::Scalar::all(0), cv::Scalar::all(256));
  const int rows = img.rows, cols = img.cols;
  const size_t n = static_cast<size_t>(rows) * cols;
  std::string planes(3 * n, '\0');
  for (int c = 0; c < 3; ++c) {
    auto value = [&](int y, int x) -> int {  // G, B - G, R - G (mod 256)
      const cv::Vec3b p = img.at<cv::Vec3b>(y, x);
      return c == 0 ? p[1] : ((c == 1 ? p[0] : p[2]) - p[1]) & 0xff;
    };
    for (int y = 0; y < rows; ++y) {
      for (int x = 0; x < cols; ++x) {
        const int pred = y == 0 ? (x > 0 ? value(y, x - 1) : 0)
                                : (x == 0 ? value(y - 1, 0) : (value(y, x - 1) + value(y - 1, x)) >> 1);
        planes[c * n + static_cast<size_t>(y) * cols + x] = static_cast<char>((value(y, x) - pred) & 0xff);
      }
    }
  }
  struct {
    char magic[4] = {'R', 'C', 'I', 'M'};
    uint32_t version = 2;
    int32_t rows, cols, type;
    uint64_t raw_size;
  } h;
  h.rows = rows;
  h.cols = cols;
  h.type = CV_8UC3;
  h.raw_size = 3 * n;
  std::string blob(reinterpret_cast<const char*>(&h), sizeof(h));
  blob += CompressBytes(planes);
  const cv::Mat back = DecodeImageBlob(blob);
  ASSERT_EQ(back.type(), CV_8UC3);
  EXPECT_EQ(cv::norm(img, back, cv::NORM_INF), 0.0);
  // What is written today is version 3, and also exact.
  const std::string now = EncodeImageBlob(img);
  uint32_t version = 0;
  std::memcpy(&version, now.data() + 4, 4);
  EXPECT_EQ(version, 3u);
  EXPECT_EQ(cv::norm(img, DecodeImageBlob(now), cv::NORM_INF), 0.0);
}

TEST(ImageIoTest, DepthBlobOfRealFramesIsBitExactAndSmall) {
  for (const char* session : {"rgbd_dataset_freiburg1_desk_9frames", "rgbd_dataset_freiburg3_cabinet_keyframes"}) {
    const auto dir = test::SampleDataDir() / session / "depth";
    size_t files = 0, bytes = 0, raw = 0;
    for (const auto& f : std::filesystem::directory_iterator(dir)) {
      const cv::Mat units = DecodeImage(test::ReadFileOrDie(f.path()));
      ASSERT_EQ(units.type(), CV_16UC1);
      cv::Mat depth;
      units.convertTo(depth, CV_32F, 1.0 / 5000);  // as the frame decoder makes it
      const std::string blob = EncodeDepthBlob(depth, 5000);
      cv::Mat back;
      std::string error;
      ASSERT_TRUE(DecodeDepthBlob(blob, &back, &error)) << error;
      EXPECT_TRUE(SameBits(depth, back)) << f.path();
      bytes += blob.size();
      raw += depth.total() * 4;
      ++files;
    }
    EXPECT_GT(files, 0u);
    // Whole sensor units: far below the 4 bytes per pixel of the floats (a 16-bit plane at most).
    EXPECT_LT(bytes * 4, raw) << session;
  }
}

TEST(ImageIoTest, DepthBlobKeepsEveryOtherValueBitForBit) {
  cv::Mat depth(24, 32, CV_32FC1);
  const float step = DepthStep(5000);
  for (int y = 0; y < depth.rows; ++y)
    for (int x = 0; x < depth.cols; ++x) depth.at<float>(y, x) = static_cast<float>(100 * y + x) * step;
  // The values a unit count cannot stand for: NaN, -0, infinity, negative, between two units, above 2^16 units.
  depth.at<float>(0, 1) = std::numeric_limits<float>::quiet_NaN();
  depth.at<float>(1, 2) = -0.0f;
  depth.at<float>(2, 3) = std::numeric_limits<float>::infinity();
  depth.at<float>(3, 4) = -1.5f;
  depth.at<float>(4, 5) = 1.00001f;
  depth.at<float>(5, 6) = 70000 * step;
  cv::Mat back;
  std::string error;
  ASSERT_TRUE(DecodeDepthBlob(EncodeDepthBlob(depth, 5000), &back, &error)) << error;
  EXPECT_TRUE(SameBits(depth, back));
  // Metric floats (no sensor units): the float planes, also exact; and a wrong scale changes nothing.
  cv::Mat metric(20, 30, CV_32FC1);
  cv::randu(metric, cv::Scalar(0.3), cv::Scalar(4.0));
  for (double units : {5000.0, 1000.0, 0.0}) {
    ASSERT_TRUE(DecodeDepthBlob(EncodeDepthBlob(metric, units), &back, &error)) << error;
    EXPECT_TRUE(SameBits(metric, back)) << units;
  }
  EXPECT_EQ(EncodeDepthBlob(depth, 5000), EncodeDepthBlob(depth.clone(), 5000));  // deterministic
  const cv::Mat empty(0, 0, CV_32FC1);
  ASSERT_TRUE(DecodeDepthBlob(EncodeDepthBlob(empty, 5000), &back, &error)) << error;
  EXPECT_TRUE(back.empty());
}

TEST(ImageIoTest, DamagedDepthBlobIsAnErrorNotACrash) {
  cv::Mat depth(24, 32, CV_32FC1, cv::Scalar(1.0));
  const std::string blob = EncodeDepthBlob(depth, 5000);
  cv::Mat back;
  std::string error;
  EXPECT_FALSE(DecodeDepthBlob(blob.substr(0, blob.size() - 3), &back, &error));
  EXPECT_NE(error.find("damaged or truncated"), std::string::npos) << error;
  EXPECT_FALSE(DecodeDepthBlob("RCDZ", &back, &error));
  EXPECT_FALSE(DecodeDepthBlob(EncodeDepthExr(depth), &back, &error));
  EXPECT_NE(error.find("bad magic"), std::string::npos) << error;
  std::string huge = blob;
  const int32_t rows = 1 << 30;
  std::memcpy(huge.data() + 8, &rows, 4);  // a header asking for 2^30 x 32 pixels
  EXPECT_FALSE(DecodeDepthBlob(huge, &back, &error));
  EXPECT_NE(error.find("out of range"), std::string::npos) << error;
}

}  // namespace
}  // namespace recon

#include "pipeline/core/compress.h"
#include "pipeline/core/error.h"

namespace recon {
namespace {

TEST(CompressTest, RoundTripsAndRefusesDamageAndHugeClaims) {
  std::string data(100000, '\0');
  for (size_t i = 0; i < data.size(); i += 7) data[i] = static_cast<char>(i % 251);
  const std::string z = CompressBytes(data);
  EXPECT_LT(z.size(), data.size() / 2);
  std::string back, error;
  ASSERT_TRUE(DecompressBytes(z, &back, &error)) << error;
  EXPECT_EQ(back, data);
  EXPECT_FALSE(DecompressBytes(z.substr(0, z.size() - 5), &back, &error));
  EXPECT_FALSE(DecompressBytes("not zstd", &back, &error));
  EXPECT_FALSE(DecompressBytes(z, &back, &error, 1000));  // the frame says 100000 bytes
  EXPECT_NE(error.find("out of range"), std::string::npos) << error;
  ASSERT_TRUE(DecompressBytes(CompressBytes(""), &back, &error)) << error;
  EXPECT_TRUE(back.empty());
}

// Larger than one piece: several concatenated frames, the same bytes whether the pieces are
// compressed in order or out of order (as a parallel loop may), each frame's damage detected.
TEST(CompressTest, PiecesAreIndependentOfOrderAndEachIsChecked) {
  std::string data(2 * kCompressChunkBytes + 12345, '\0');
  uint32_t x = 1;
  for (size_t i = 0; i < data.size(); i += 3) {
    x = x * 1664525u + 1013904223u;
    data[i] = static_cast<char>(x >> 24);
  }
  const std::string in_order = CompressBytes(data);
  std::vector<size_t> order;
  const std::string reversed = CompressBytes(data, [&](size_t n, const std::function<void(size_t)>& fn) {
    for (size_t i = n; i-- > 0;) {
      order.push_back(i);
      fn(i);
    }
  });
  EXPECT_EQ(order, (std::vector<size_t>{2, 1, 0}));
  EXPECT_EQ(in_order, reversed);
  std::string back, error;
  ASSERT_TRUE(DecompressBytes(in_order, &back, &error)) << error;
  EXPECT_EQ(back, data);
  // The claim of all frames together is checked before anything is allocated.
  EXPECT_FALSE(DecompressBytes(in_order, &back, &error, data.size() - 1));
  EXPECT_NE(error.find("out of range"), std::string::npos) << error;
  // Trailing bytes that are no frame, and a byte flipped in the last frame's header, are refused.
  EXPECT_FALSE(DecompressBytes(in_order + "junk", &back, &error));
  EXPECT_NE(error.find("not a zstd frame"), std::string::npos) << error;
  EXPECT_FALSE(DecompressBytes(in_order.substr(0, in_order.size() - 1), &back, &error));
}

}  // namespace
}  // namespace recon
