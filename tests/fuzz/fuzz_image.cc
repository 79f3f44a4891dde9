// PNG and JPEG bytes, through our decoder DecodeImage (libpng / libjpeg-turbo): an empty Mat for what
// it cannot decode, else an 8- or 16-bit image of 1 to 4 channels.
#include "pipeline/core/error.h"
#include "pipeline/core/image_io.h"
#include "tests/fuzz/fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace recon;
  fuzz::ExpectReturnOrError("image", [&] {
    const cv::Mat m = DecodeImage(fuzz::AsText(data, size));
    if (!m.empty())
      fuzz::Require(
          m.dims == 2 && (m.depth() == CV_8U || m.depth() == CV_16U) && m.channels() >= 1 && m.channels() <= 4, "image",
          "decoded an image of a type DecodeImage does not return");
  });
  return 0;
}
