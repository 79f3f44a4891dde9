// The cache's depth blob ("RCDZ": 16-bit sensor units plus exact exceptions, or float byte planes; zstd)
// through DecodeDepthBlob, and the zstd wrapper DecompressBytes the export stage reads its TSDF with.
// Either returns false with a reason or decodes; a decoded depth image encodes back (with any step) to a
// blob that decodes to the same bits, since the format is lossless for every float.
#include <cstring>

#include "pipeline/core/compress.h"
#include "pipeline/core/image_io.h"
#include "tests/fuzz/fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace recon;
  const std::string_view bytes = fuzz::AsText(data, size);
  fuzz::ExpectReturnOrError("depth_blob", [&] {
    cv::Mat depth;
    std::string error;
    if (DecodeDepthBlob(bytes, &depth, &error)) {
      fuzz::Require(depth.type() == CV_32FC1 && depth.isContinuous(), "depth_blob", "decoded depth is not CV_32FC1");
      for (const double units : {5000.0, 1000.0, 0.0}) {
        cv::Mat again;
        fuzz::Require(DecodeDepthBlob(EncodeDepthBlob(depth, units), &again, &error) && again.size() == depth.size() &&
                          (depth.total() == 0 || std::memcmp(again.data, depth.data, depth.total() * 4) == 0),
                      "depth_blob", "a decoded depth blob does not survive encoding and decoding again");
      }
    } else {
      fuzz::Require(!error.empty(), "depth_blob", "DecodeDepthBlob failed without a reason");
    }
    std::string out;
    error.clear();
    if (DecompressBytes(bytes, &out, &error, uint64_t{1} << 26)) {
      std::string back;
      fuzz::Require(DecompressBytes(CompressBytes(out), &back, &error, uint64_t{1} << 26) && back == out, "depth_blob",
                    "DecompressBytes does not undo CompressBytes");
    } else {
      fuzz::Require(!error.empty(), "depth_blob", "DecompressBytes failed without a reason");
    }
  });
  return 0;
}
