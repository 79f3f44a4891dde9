// Open3D's camera_intrinsic.json (width, height, column-major intrinsic_matrix), through ReadSession
// on an Open3D/Redwood session folder with one colour and one depth file (never opened: ReadSession
// reads only names and metadata).
#include <cmath>

#include "pipeline/core/error.h"
#include "stages/decode/session.h"
#include "tests/fuzz/fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace recon;
  const std::filesystem::path dir = fuzz::ScratchDir() / "session";
  static const bool layout = [&] {
    fuzz::WriteBytes(dir / "color" / "000000.jpg", "");
    fuzz::WriteBytes(dir / "depth" / "000000.png", "");
    return true;
  }();
  (void)layout;
  fuzz::WriteBytes(dir / "camera_intrinsic.json", fuzz::AsText(data, size));
  fuzz::ExpectReturnOrError("intrinsic_json", [&] {
    const SessionInfo s = ReadSession(dir, DecodeOptions());
    const Intrinsics& k = s.intrinsics;
    fuzz::Require(s.intrinsics_source == "intrinsic JSON", "intrinsic_json", "intrinsics not from the JSON");
    fuzz::Require(k.width > 0 && k.height > 0 && k.fx > 0 && k.fy > 0 && std::isfinite(k.fx) && std::isfinite(k.fy) &&
                      std::isfinite(k.cx) && std::isfinite(k.cy),
                  "intrinsic_json", "accepted intrinsics that are not a camera (size or focal length not positive)");
  });
  return 0;
}
