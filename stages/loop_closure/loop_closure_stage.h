// The loop_closure stage: keyframes chosen by motion along the odometry, loop candidates from three
// sources (a buffer of keyframes sampled over the whole session, bag-of-words retrieval, spatial
// proximity under the current estimate), and geometric verification of each candidate with the
// 2D + 3D registration under stricter gates. Candidates are cheap to list; their verifications are
// independent, cached items computed in parallel. Which verified candidates become loops is decided
// afterwards, over all of them (loop_acceptance.h, loop_consistency.h): it is cheap, depends on every
// loop, and is not cached.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "pipeline/config/options.h"
#include "pipeline/core/edge.h"
#include "pipeline/stage/context.h"
#include "stages/decode/session.h"
#include "stages/features/cloud_stage.h"
#include "stages/features/features_stage.h"
#include "stages/loop_closure/loop_acceptance.h"
#include "stages/loop_closure/vocabulary.h"
#include "stages/registration/registration_stage.h"

namespace recon {

// Options of the loop_closure stage (YAML section "loop_closure").
struct LoopClosureOptions {
  bool enabled = true;                  // look for loops at all
  double keyframe_translation = 0.10;   // m: a new keyframe once the camera moved this far from the last one
  double keyframe_rotation_deg = 10.0;      // degrees: or turned this much
  int keyframe_every = 0;               // > 0: every k-th frame is a keyframe instead (motion is ignored)
  int buffer_size = 12;                 // keyframes sampled uniformly over the session so far
  int bow_top_k = 3;                    // appearance candidates per keyframe
  double min_time_gap = 5.0;            // s: keyframes closer in time are neighbours, not loops
  double spatial_radius = 1.0;          // m: spatial candidates within this under the odometry estimate
  double spatial_angle_deg = 45.0;          // degrees: and viewing directions within this
  int max_candidates = 8;               // verified per keyframe, at most (best appearance first)
  int min_inliers = 40;                 // 2D verification needs this many RANSAC inliers
  double min_fitness = 0.5;             // 3D verification needs this ICP fitness
  double drift_translation = 0.10;      // fraction of the path between the keyframes the odometry may have drifted
  double drift_rotation_deg_per_m = 5.0;          // degrees per metre of path it may have turned wrongly
  double drift_floor_translation = 0.3; // m, drift allowed even over a short path
  double drift_floor_rotation_deg = 10.0;   // degrees
  std::string vocabulary = "session";   // "session": train on the session's keyframes; else a path to a trained file

  void Describe(OptionVisitor& v);
  void Check() const;
};

// A verified loop and where it came from.
struct LoopRecord {
  Edge edge;                  // type "loop", T_i_j from the registration (i the earlier keyframe)
  std::string sources;        // buffer, bow, spatial (comma-separated)
  double bow_score = 0;       // appearance score of the pair (0 when not computed)
};

// The keyframes loop closure works on, chosen by motion along the odometry (or every k-th frame).
struct Keyframes {
  std::vector<size_t> frames;       // session frame indices, in time order
  std::vector<size_t> position;     // index of each into the odometry's trajectory
  std::vector<double> path_length;  // m travelled along the odometry up to each
};
Keyframes SelectKeyframes(const Odometry& odometry, const LoopClosureOptions& options);

// The vocabulary stage: its cache folder and the version of its entries.
inline constexpr const char* kVocabularyStageName = "vocabulary";
inline constexpr int kVocabularyVersion = 1;

// The vocabulary stage's options: the loop_closure section (keyframes, `enabled`, `vocabulary`: "session"
// or a trained file) and the vocabulary section (training).
struct VocabularyConfig {
  LoopClosureOptions loop_closure;
  VocabularyOptions vocabulary;
};

struct VocabularyInputs {
  const FeaturesStage& features;
  const Odometry& odometry;
};

// What the vocabulary stage produces: the keyframes and the vocabulary (none when loop closure is
// off or there are fewer than two keyframes: nothing to retrieve).
struct KeyframeVocabulary {
  Keyframes keyframes;
  std::optional<Vocabulary> vocabulary;
};

// Selects the keyframes and reads or trains the vocabulary; a vocabulary trained on the session's
// own keyframes is one cached item keyed by their features.
KeyframeVocabulary RunVocabulary(RunContext* ctx, const VocabularyInputs& in, const VocabularyConfig& config);

// The images a candidate's later keyframe is verified with when they are not its own: a frame of
// these feature stages (the session's, or another session's decoded in the same cache).
struct CandidateView {
  const FeaturesStage* features = nullptr;  // its ORB features (and their intrinsics)
  const CloudStage* clouds = nullptr;       // its keyframe cloud, when the stage has one for the frame
  size_t frame = 0;                         // frame index in those stages
  std::string label;                        // for loops.json, e.g. "fr1/desk frame 3"
};

// A candidate the detector did not propose, verified, judged and reported as the detected ones are.
// Tests inject wrong loops with real appearance through it: pairs of keyframes that do not see the same
// place, or a keyframe paired with the images of another place (`view`).
struct ExtraCandidate {
  size_t match_frame = 0;             // the earlier keyframe (session frame index)
  size_t query_frame = 0;             // the later keyframe (session frame index)
  std::optional<CandidateView> view;  // the images verified for the later keyframe (default: its own)
  std::string source = "extra";       // its "sources" in loops.json
};

struct LoopClosureInputs {
  const SessionInfo& session;
  const FeaturesStage& features;
  const CloudStage& clouds;
  const Odometry& odometry;
  const KeyframeVocabulary& keyframes;
  const std::vector<ExtraCandidate>* extra_candidates = nullptr;  // verified after the detected ones
};

// Loop verification registers pairs as registration does, under stricter gates; acceptance decides
// over the verified candidates.
struct LoopClosureConfig {
  LoopClosureOptions loop_closure;
  RegistrationOptions registration;
  MatchOptions matching;
  RansacOptions ransac;
  GlobalOptions global;
  IcpOptions icp;
  LoopAcceptanceOptions acceptance;
};

// What loop closure produces.
struct LoopClosureResult {
  std::vector<size_t> keyframes;               // session frame indices, in time order
  std::vector<LoopRecord> loops;               // accepted: verified, within the drift bound, consistent
  nlohmann::json candidates = nlohmann::json::array();  // every candidate with its verdict (loops.json)
};

class LoopClosureStage {
 public:
  static constexpr const char* kName = "loop_closure";
  // 2: ICP's normal equations summed in fixed chunks (parallel): estimates differ in the last bits.
  static constexpr int kVersion = 2;

  LoopClosureStage(RunContext* ctx, const LoopClosureInputs& in, const LoopClosureConfig& config);

  LoopClosureResult Run();

 private:
  struct Candidate {
    size_t query;    // keyframe index (into keyframes_) of the later keyframe
    size_t match;    // of the earlier one
    std::string sources;
    double bow_score = 0;
    std::optional<CandidateView> view;  // the later keyframe's images, when not its own
  };
  std::vector<Candidate> ListCandidates(const Vocabulary& vocabulary);
  void AddExtraCandidates(const std::vector<ExtraCandidate>& extra, std::vector<Candidate>* candidates) const;
  Edge Verify(const Candidate& c, uint64_t seed) const;
  bool WithinDrift(const Candidate& c, const Edge& e, std::string* why) const;
  // The images verified for a candidate's later keyframe: its view, else the keyframe's own.
  CandidateView LaterView(const Candidate& c) const;
  // The strict 3D test's expected RMSE for a candidate's clouds (ExpectedAlignedRmse).
  double ExpectedRmse(const Candidate& c) const;
  // The verdicts on the verified candidates (loop_closure_verdicts.cc): the single-candidate rules,
  // the drift bound, then pairwise consistency among the loops left.
  LoopClosureResult Decide(const std::vector<Candidate>& candidates, const std::vector<Edge>& edges) const;

  RunContext* ctx_;
  const SessionInfo* session_;
  const FeaturesStage* features_;
  const CloudStage* clouds_;
  const Odometry* registration_;              // the odometry chain (step informations), for consistency
  const std::vector<StampedPose>* odometry_;  // per features frame
  const Keyframes* keyframes_;
  const std::optional<Vocabulary>* vocabulary_;
  LoopClosureOptions options_;
  RegistrationOptions reg_options_;
  MatchOptions match_;
  RansacOptions ransac_;
  GlobalOptions global_;
  IcpOptions icp_;
  LoopAcceptanceOptions acceptance_;
  const std::vector<ExtraCandidate>* extra_;
};

}  // namespace recon
