// The TUM lists rgb.txt and depth.txt ("timestamp filename" per line), through ReadSession on a
// session folder. The input is split at its first line "# depth.txt": the part before is rgb.txt, the
// part after depth.txt (without that line, both files get the whole input).
#include <string>

#include "pipeline/core/error.h"
#include "stages/decode/session.h"
#include "tests/fuzz/fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace recon;
  const std::string_view text = fuzz::AsText(data, size);
  constexpr std::string_view kMarker = "# depth.txt\n";
  std::string_view rgb = text, depth = text;
  const size_t at = text.find(kMarker);
  if (at != std::string_view::npos && (at == 0 || text[at - 1] == '\n')) {
    rgb = text.substr(0, at);
    depth = text.substr(at + kMarker.size());
  }
  const std::filesystem::path dir = fuzz::ScratchDir() / "session";
  fuzz::WriteBytes(dir / "rgb.txt", rgb);
  fuzz::WriteBytes(dir / "depth.txt", depth);
  fuzz::ExpectReturnOrError("session_lists", [&] {
    DecodeOptions options;
    options.sensor = "tum_fr1";  // intrinsics from the preset: the lists are what is under test
    const SessionInfo s = ReadSession(dir, options);
    fuzz::Require(!s.frames.empty(), "session_lists", "ReadSession returned a session without frames");
    for (size_t i = 1; i < s.frames.size(); ++i)
      fuzz::Require(s.frames[i].t > s.frames[i - 1].t, "session_lists", "frames are not in time order");
  });
  return 0;
}
