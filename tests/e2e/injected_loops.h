// Wrong loop candidates with real appearance, injected into a run through a stage inserted before
// loop_closure (StageResults::extra_loop_candidates): they are verified, judged and reported by the
// same code as the detected candidates. Two kinds, both wrong by construction:
//  - foreign: a keyframe of the session paired with a frame of ANOTHER sequence (real images, decoded
//    and featured by the real stages into the same cache, in a RunContext of their own), attributed
//    to a later keyframe of the session;
//  - aliased: keyframe i paired with keyframe j, but verified with the images of a keyframe m that
//    does see what i sees (ground truth says so) and whose true pose differs from j's by at least
//    `min_offset_m` or `min_offset_deg` - perceptual aliasing: the verification may well succeed,
//    and its estimate is wrong for (i, j) by that much.
// Node pairs are at least loop_closure.min_time_gap apart, as the detector's are.
#pragma once

#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "pipeline/run/pipeline.h"
#include "pipeline/run/stage_table.h"
#include "tests/support/test_support.h"

namespace recon::test {

struct InjectionSpec {
  std::vector<std::filesystem::path> foreign_sessions;  // sequences the foreign frames come from
  int foreign = 25;                                     // foreign candidates
  int aliased = 25;                                     // aliased candidates
  // An aliased candidate's node is at least this far from its images' (5x the ~0.03 m error of a
  // verified loop on cabinet), or turned this much: its estimate is wrong by as much.
  double min_offset_m = 0.15;
  double min_offset_deg = 10.0;
  unsigned seed = 19;  // of the choices (deterministic)
};

inline constexpr const char* kSourceForeign = "injected_foreign";
inline constexpr const char* kSourceAliased = "injected_aliased";

// The default stage table with a stage "inject_loops" after vocabulary that adds the candidates.
StageTable WithInjectedLoops(const InjectionSpec& spec);

// Runs a session through `table` until optimisation in `work` (threads 2, warnings only), with the
// "section.key=value" overrides `sets`.
RunResult RunSession(const std::filesystem::path& session, const std::filesystem::path& work, const std::string& name,
                     const StageTable& table, const std::vector<std::string>& sets = {});

// What the injected candidates came to, from loops.json: per source, how many were injected, accepted
// and rejected by which test.
struct InjectionOutcome {
  int injected = 0, accepted = 0;
  std::map<std::string, std::map<std::string, int>> rejected_by;  // source -> kind -> count
  std::vector<std::string> accepted_lines;                        // the accepted injected candidates
  std::string Describe() const;
};
InjectionOutcome OutcomeOf(const nlohmann::json& loops_json);

// The accepted loops of loops.json that were not injected, as "(i,j)".
std::vector<std::string> DetectedLoops(const nlohmann::json& loops_json);

// Runs `session` without and with the injected candidates and checks that none of them was accepted
// and that the optimised ATE is within 5 % of the run without them. For scale, it also reports how
// many the acceptance would let through with its strict tests relaxed to the verification's own
// gates and without the consistency tests (the drift bound alone, as before issue 19).
void CheckInjectedLoopsAreRejected(const std::filesystem::path& session, const InjectionSpec& spec);

}  // namespace recon::test
