// The image decoders against OpenCV on fr3/teddy (../shared): 400 more PNGs of another sensor.
#include <gtest/gtest.h>

#include "tests/core/decode_compare.h"

namespace recon {
namespace {

TEST(ImageIoTeddyTest, DecodesTheTeddyImagesExactlyAsOpenCv) {
  const test::DecodedCounts n =
      test::ExpectSessionImagesSameAsOpenCv({test::SharedDataDir() / "rgbd_dataset_freiburg3_teddy_200frames"}, 7);
  EXPECT_GT(n.png, 50u);  // every 7th of 200 colour and 200 depth images
}

}  // namespace
}  // namespace recon
