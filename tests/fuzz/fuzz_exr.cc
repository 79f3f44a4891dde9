// Float depth EXR bytes, through DecodeDepthExr (our reader of the cache's own layout, else OpenEXR):
// false with a reason, or a CV_32FC1 image.
#include "pipeline/core/error.h"
#include "pipeline/core/image_io.h"
#include "tests/fuzz/fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace recon;
  fuzz::ExpectReturnOrError("exr", [&] {
    cv::Mat depth;
    std::string error;
    if (DecodeDepthExr(fuzz::AsText(data, size), &depth, &error))
      fuzz::Require(!depth.empty() && depth.type() == CV_32FC1, "exr", "decoded depth that is not CV_32FC1");
    else
      fuzz::Require(!error.empty(), "exr", "DecodeDepthExr failed without a reason");
  });
  return 0;
}
