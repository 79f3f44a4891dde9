// What a stage declares about itself as data, so that the graph can be listed, cached and compared
// from the declarations alone (the idea of Meshroom's node descriptions): its name, the version of its
// results, the unit of its cache entries, the stages whose results it reads and the config sections
// whose options are part of its keys.
#pragma once

#include <string>
#include <vector>

namespace recon {

// The unit of a stage's cache entries.
enum class Granularity {
  kFrame,     // one entry per decoded frame
  kKeyframe,  // one per keyframe (features_3d's every k-th frame, loop closure's candidate pairs of keyframes)
  kPair,      // one per registered frame pair
  kSession,   // one (or a few artefacts) per session
};

inline const char* GranularityName(Granularity g) {
  switch (g) {
    case Granularity::kFrame: return "frame";
    case Granularity::kKeyframe: return "keyframe";
    case Granularity::kPair: return "pair";
    case Granularity::kSession: return "session";
  }
  return "?";
}

struct StageDecl {
  std::string name;                   // cache folder, run.json "stages" name, --until / --force value
  int version = 1;                    // bumped when the results change for equal inputs
  Granularity granularity = Granularity::kSession;
  std::vector<std::string> reads;     // upstream stages whose results it reads
  std::vector<std::string> sections;  // config sections whose options enter its cache keys
  std::string produces;               // one line: what it makes
};

}  // namespace recon
