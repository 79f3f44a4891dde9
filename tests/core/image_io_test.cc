#include "pipeline/core/image_io.h"

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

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

}  // namespace
}  // namespace recon
