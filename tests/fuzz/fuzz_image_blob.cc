// Our cache's image blob ("RCIM" header + zstd pixels), through DecodeImageBlob: an empty Mat for
// what is not such a blob; what it decodes encodes back to a blob that decodes to the same pixels.
#include <cstring>

#include "pipeline/core/error.h"
#include "pipeline/core/image_io.h"
#include "tests/fuzz/fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace recon;
  fuzz::ExpectReturnOrError("image_blob", [&] {
    const cv::Mat m = DecodeImageBlob(fuzz::AsText(data, size));
    if (m.empty()) return;
    const cv::Mat again = DecodeImageBlob(EncodeImageBlob(m));
    fuzz::Require(again.type() == m.type() && again.size() == m.size() &&
                      (m.total() == 0 || std::memcmp(again.data, m.data, m.total() * m.elemSize()) == 0),
                  "image_blob", "a decoded blob does not survive encoding and decoding again");
  });
  return 0;
}
