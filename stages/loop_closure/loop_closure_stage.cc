#include "stages/loop_closure/loop_closure_stage.h"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <stdexcept>

#include "pipeline/core/error.h"
#include "pipeline/core/fs.h"
#include "pipeline/core/rigid.h"
#include "pipeline/stage/cached_item.h"
#include "pipeline/stage/item_stage.h"
#include "stages/loop_closure/bow_database.h"

namespace recon {

void LoopClosureOptions::Describe(OptionVisitor& v) {
  v.Field("enabled", &enabled, Any().Doc("look for loop closures"));
  v.Field("keyframe_translation", &keyframe_translation, Range(0, 100).Doc("m moved since the last keyframe"));
  v.Field("keyframe_rotation_deg", &keyframe_rotation_deg,
          Range(0, 180).Doc("degrees turned since the last keyframe").RenamedFrom("keyframe_rotation"));
  v.Field("keyframe_every", &keyframe_every, Range(0, 1e6).Doc("> 0: every k-th frame is a keyframe instead"));
  v.Field("buffer_size", &buffer_size, Range(0, 1000).Doc("keyframes sampled uniformly over the session so far"));
  v.Field("bow_top_k", &bow_top_k, Range(0, 100).Doc("bag-of-words candidates per keyframe"));
  v.Field("min_time_gap", &min_time_gap, Range(0, 1e6).Doc("s: nearer keyframes are neighbours, not loops"));
  v.Field("spatial_radius", &spatial_radius, Range(0, 100).Doc("m: spatial candidates within this distance"));
  v.Field("spatial_angle_deg", &spatial_angle_deg,
          Range(0, 180).Doc("degrees: and within this viewing angle").RenamedFrom("spatial_angle"));
  v.Field("max_candidates", &max_candidates, Range(1, 1000).Doc("candidates verified per keyframe, at most"));
  v.Field("min_inliers", &min_inliers, Range(3, 1e6).Doc("2D verification: RANSAC inliers needed"));
  v.Field("min_fitness", &min_fitness, Range(0, 1).Doc("3D verification: ICP fitness needed"));
  v.Field("drift_translation", &drift_translation, Range(0, 10).Doc("odometry drift allowed, fraction of the path"));
  v.Field("drift_rotation_deg_per_m", &drift_rotation_deg_per_m,
          Range(0, 360).Doc("odometry drift allowed, degrees per metre of path").RenamedFrom("drift_rotation"));
  v.Field("drift_floor_translation", &drift_floor_translation, Range(0, 100).Doc("m of drift allowed at least"));
  v.Field("drift_floor_rotation_deg", &drift_floor_rotation_deg,
          Range(0, 180).Doc("degrees of drift allowed at least").RenamedFrom("drift_floor_rotation"));
  v.Field("vocabulary", &vocabulary, Any().Doc("session (train on the keyframes) or a trained vocabulary file"));
}

void LoopClosureOptions::Check() const {
  CheckSpecs(*this);
  if (vocabulary.empty()) throw OptionError("vocabulary", "must be 'session' or a file path");
}

LoopClosureStage::LoopClosureStage(RunContext* ctx, const LoopClosureInputs& in, const LoopClosureConfig& config)
    : ctx_(ctx), session_(&in.session), features_(&in.features), clouds_(&in.clouds), registration_(&in.odometry),
      odometry_(&in.odometry.trajectory), keyframes_(&in.keyframes.keyframes), vocabulary_(&in.keyframes.vocabulary),
      options_(config.loop_closure), reg_options_(config.registration), match_(config.matching),
      ransac_(config.ransac), global_(config.global), icp_(config.icp), acceptance_(config.acceptance),
      extra_(in.extra_candidates) {
  acceptance_.Check();
  // Verification is stricter than odometry: a false loop bends the whole graph, a missed one costs little.
  ransac_.min_inliers = std::max(ransac_.min_inliers, options_.min_inliers);
  icp_.min_fitness = std::max(icp_.min_fitness, options_.min_fitness);
}

Keyframes SelectKeyframes(const Odometry& odometry, const LoopClosureOptions& options) {
  const std::vector<StampedPose>& poses = odometry.trajectory;
  Keyframes out;
  double path = 0;
  for (size_t k = 0; k < poses.size(); ++k) {
    if (k > 0) path += (poses[k].world_from_cam.translation() - poses[k - 1].world_from_cam.translation()).norm();
    bool take = out.frames.empty();
    if (!take && options.keyframe_every > 0) {
      take = k % static_cast<size_t>(options.keyframe_every) == 0;
    } else if (!take) {
      const Eigen::Isometry3d rel = poses[out.position.back()].world_from_cam.inverse() * poses[k].world_from_cam;
      take = rel.translation().norm() >= options.keyframe_translation ||
             RotationDeg(rel.linear()) >= options.keyframe_rotation_deg;
    }
    if (!take) continue;
    out.frames.push_back(odometry.frames[k]);
    out.position.push_back(k);
    out.path_length.push_back(path);
  }
  return out;
}

KeyframeVocabulary RunVocabulary(RunContext* ctx, const VocabularyInputs& in, const VocabularyConfig& config) {
  KeyframeVocabulary out;
  out.keyframes = SelectKeyframes(in.odometry, config.loop_closure);
  if (!config.loop_closure.enabled || out.keyframes.frames.size() < 2) return out;
  const LoopClosureOptions& options = config.loop_closure;
  const std::vector<size_t>& keyframes = out.keyframes.frames;
  if (options.vocabulary != "session") {
    const std::string bytes = ReadInputFile(options.vocabulary);
    Vocabulary v;
    std::string error;
    if (!Vocabulary::Deserialize(bytes, &v, &error))
      throw InputError(options.vocabulary + ": not a recon vocabulary file: " + error);
    out.vocabulary = std::move(v);
    return out;
  }
  // Trained on the session's own keyframes, cached as one item.
  KeyBuilder kb(kVocabularyStageName, kVocabularyVersion);
  kb.Options(CanonicalOf(config.vocabulary));
  for (size_t f : keyframes) kb.Input(fmt::format("kf{}", f), in.features.key(f));
  const StageKey key = MakeKey(kb);
  SequentialStats stats(ctx, kVocabularyStageName, kVocabularyVersion);
  stats.Add(key.digest, "session vocabulary");
  const auto t0 = std::chrono::steady_clock::now();
  Vocabulary v = GetOrCompute<Vocabulary>(
      ctx, kVocabularyStageName, kVocabularyVersion, key,
      [&]() {
        std::vector<cv::Mat> descriptors(keyframes.size());
        ctx->ParallelFor(keyframes.size(), [&](size_t k) { descriptors[k] = in.features.Get(keyframes[k]).descriptors; });
        return Vocabulary::Train(descriptors, config.vocabulary, key.digest.low);
      },
      [](const Vocabulary& voc, EntryWriter* w) {
        w->AddFile("vocabulary.bin", voc.Serialize());
        w->SetMeta({{"words", voc.size()}});
      },
      [](const CacheEntry& e) {
        Vocabulary voc;
        std::string error;
        if (!Vocabulary::Deserialize(e.File("vocabulary.bin"), &voc, &error))
          throw std::runtime_error("vocabulary.bin: " + error);
        return voc;
      },
      &stats);
  stats.Finish(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  out.vocabulary = std::move(v);
  return out;
}

std::vector<LoopClosureStage::Candidate> LoopClosureStage::ListCandidates(const Vocabulary& vocabulary) {
  const size_t n = keyframes_->frames.size();
  std::vector<BowVector> bow(n);
  ctx_->ParallelFor(n, [&](size_t k) {
    const FrameTimer timer(ctx_, kName, keyframes_->frames[k]);
    bow[k] = vocabulary.Transform(features_->Get(keyframes_->frames[k]).descriptors);
  });
  BowDatabase db(&vocabulary);
  std::vector<Candidate> out;
  size_t eligible = 0;  // keyframes [0, eligible) are far enough in time from the query
  const double cos_limit = std::cos(options_.spatial_angle_deg * M_PI / 180.0);
  for (size_t q = 0; q < n; ++q) {
    const FrameTimer timer(ctx_, kName, keyframes_->frames[q]);
    const double tq = session_->frames[keyframes_->frames[q]].t;
    while (eligible < q && tq - session_->frames[keyframes_->frames[eligible]].t >= options_.min_time_gap) {
      db.Add(static_cast<int>(eligible), bow[eligible]);
      ++eligible;
    }
    if (eligible == 0) continue;
    std::map<size_t, std::string> sources;
    auto add = [&](size_t m, const char* source) {
      std::string& s = sources[m];
      if (s.find(source) == std::string::npos) s += s.empty() ? source : std::string(",") + source;
    };
    // (a) A buffer of keyframes sampled uniformly over the session so far, plus the most recent: old places
    //     stay candidates however long the session grows, at a fixed cost per query.
    const size_t b = static_cast<size_t>(options_.buffer_size);
    for (size_t s = 0; s < b && eligible > 0; ++s)
      add(b == 1 ? 0 : static_cast<size_t>(std::llround(static_cast<double>(s) * (eligible - 1) / (b - 1))), "buffer");
    if (b > 0) add(eligible - 1, "buffer");
    // (b) Appearance.
    for (const auto& [id, score] : db.Query(bow[q], options_.bow_top_k, {})) add(static_cast<size_t>(id), "bow");
    // (c) Spatial proximity under the odometry estimate.
    const Eigen::Isometry3d& pq = (*odometry_)[keyframes_->position[q]].world_from_cam;
    for (size_t m = 0; m < eligible; ++m) {
      const Eigen::Isometry3d& pm = (*odometry_)[keyframes_->position[m]].world_from_cam;
      if ((pm.translation() - pq.translation()).norm() > options_.spatial_radius) continue;
      if (pm.linear().col(2).dot(pq.linear().col(2)) < cos_limit) continue;
      add(m, "spatial");
    }
    std::vector<Candidate> list;
    for (const auto& [m, src] : sources) list.push_back({q, m, src, Vocabulary::Score(bow[q], bow[m]), std::nullopt});
    std::stable_sort(list.begin(), list.end(),
                     [](const Candidate& a, const Candidate& c) { return a.bow_score > c.bow_score; });
    if (list.size() > static_cast<size_t>(options_.max_candidates)) list.resize(options_.max_candidates);
    out.insert(out.end(), list.begin(), list.end());
  }
  return out;
}

void LoopClosureStage::AddExtraCandidates(const std::vector<ExtraCandidate>& extra,
                                          std::vector<Candidate>* candidates) const {
  std::map<size_t, size_t> keyframe_of;  // session frame -> keyframe index
  for (size_t k = 0; k < keyframes_->frames.size(); ++k) keyframe_of[keyframes_->frames[k]] = k;
  const auto keyframe = [&](size_t frame) {
    const auto it = keyframe_of.find(frame);
    if (it == keyframe_of.end())
      throw std::invalid_argument(fmt::format("extra loop candidate: frame {} is not a keyframe", frame));
    return it->second;
  };
  for (const ExtraCandidate& x : extra) {
    const size_t m = keyframe(x.match_frame), q = keyframe(x.query_frame);
    if (m >= q) throw std::invalid_argument("extra loop candidate: match_frame must be the earlier keyframe");
    if (x.view && (x.view->features == nullptr || x.view->clouds == nullptr))
      throw std::invalid_argument("extra loop candidate: a view needs its feature stages");
    // A candidate the detector listed already (same pair, own images) is the same verification.
    bool merged = false;
    for (Candidate& c : *candidates)
      if (!x.view && !c.view && c.match == m && c.query == q) {
        c.sources += "," + x.source;
        merged = true;
      }
    if (!merged) candidates->push_back({q, m, x.source, 0.0, x.view});
  }
}

CandidateView LoopClosureStage::LaterView(const Candidate& c) const {
  if (c.view) return *c.view;
  const size_t fj = keyframes_->frames[c.query];
  return {features_, clouds_, fj, fmt::format("frame {}", fj)};
}

Edge LoopClosureStage::Verify(const Candidate& c, uint64_t seed) const {
  const size_t fi = keyframes_->frames[c.match], fj = keyframes_->frames[c.query];
  // The later keyframe's images are its own unless the candidate names others (ExtraCandidate).
  const CandidateView view = LaterView(c);
  const FeaturesStage& features_j = *view.features;
  const CloudStage& clouds_j = *view.clouds;
  const size_t vj = view.frame;
  const FrameFeatures a = features_->Get(fi), b = features_j.Get(vj);
  // No prediction: a loop must stand on its own evidence (brute-force matching).
  Register2DResult r2 = Register2D(a, b, features_->intrinsics(), std::nullopt, false, match_, ransac_,
                                   reg_options_.refine, seed);
  Edge selected = r2.edge;
  if (clouds_->Has(fi) && clouds_j.Has(vj) && RegistrationStage::Uses3d(reg_options_)) {
    const CloudFeatures ci = clouds_->Get(fi), cj = clouds_j.Get(vj);
    std::optional<PosePrediction> init;
    if (r2.edge.ok) init = PosePrediction{r2.edge.T_i_j, "2d"};
    const Register3DResult r3 = Register3D(ci, cj, init, false, global_, icp_, seed ^ 0x9e3779b97f4a7c15ULL);
    selected = CombineEstimates(r2.edge, r3.edge, ci, cj, reg_options_.combine);
  }
  selected.i = static_cast<int>(fi);
  selected.j = static_cast<int>(fj);
  selected.t_i = session_->frames[fi].t;
  selected.t_j = session_->frames[fj].t;
  selected.type = "loop";
  return selected;
}

bool LoopClosureStage::WithinDrift(const Candidate& c, const Edge& e, std::string* why) const {
  const Eigen::Isometry3d odo =
      (*odometry_)[keyframes_->position[c.match]].world_from_cam.inverse() * (*odometry_)[keyframes_->position[c.query]].world_from_cam;
  const Eigen::Isometry3d diff = odo.inverse() * e.T_i_j;
  const double path = keyframes_->path_length[c.query] - keyframes_->path_length[c.match];
  const double max_t = std::max(options_.drift_floor_translation, options_.drift_translation * path);
  const double max_r = std::max(options_.drift_floor_rotation_deg, options_.drift_rotation_deg_per_m * path);
  const double dt = diff.translation().norm(), dr = RotationDeg(diff.linear());
  *why = fmt::format("differs from the odometry by {:.3f} m / {:.1f} deg over a {:.2f} m path (allowed {:.3f} m / "
                     "{:.1f} deg)",
                     dt, dr, path, max_t, max_r);
  return dt <= max_t && dr <= max_r;
}

LoopClosureResult LoopClosureStage::Run() {
  LoopClosureResult result;
  result.keyframes = keyframes_->frames;
  if (!options_.enabled || keyframes_->frames.size() < 2 || !vocabulary_->has_value()) return result;
  const Vocabulary& vocabulary = **vocabulary_;
  std::vector<Candidate> candidates = ListCandidates(vocabulary);
  if (extra_ != nullptr) AddExtraCandidates(*extra_, &candidates);

  ItemStageDef<Edge> def;
  def.stage = kName;
  def.version = kVersion;
  const std::string canonical = CanonicalOf(options_) + "|" + CanonicalOf(reg_options_) + "|" + CanonicalOf(match_) +
                                "|" + CanonicalOf(ransac_) + "|" + CanonicalOf(global_) + "|" + CanonicalOf(icp_);
  const std::string camera = IntrinsicsKeyText(features_->intrinsics());
  for (const Candidate& c : candidates) {
    const size_t fi = keyframes_->frames[c.match], fj = keyframes_->frames[c.query];
    // The key names the images verified: a candidate with another view of keyframe j has its own.
    const CandidateView view = LaterView(c);
    KeyBuilder kb(kName, kVersion);
    kb.Options(canonical).Value("camera", camera).Input("features_i", features_->key(fi));
    kb.Input("features_j", view.features->key(view.frame));
    if (clouds_->Has(fi) && view.clouds->Has(view.frame))
      kb.Input("cloud_i", clouds_->key(fi)).Input("cloud_j", view.clouds->key(view.frame));
    // The entry's edge names its keyframes: with another view, the images no longer say which they are.
    if (c.view) kb.Value("keyframes", fmt::format("{}-{}", fi, fj));
    def.keys.push_back(MakeKey(kb));
    def.labels.push_back(c.view ? fmt::format("loop {}-{} (view {})", fi, fj, c.view->label)
                                : fmt::format("loop {}-{}", fi, fj));
    def.frames.push_back(fj);
  }
  def.compute = [&](size_t k) { return Verify(candidates[k], def.keys[k].digest.low); };
  def.save = [](const Edge& e, EntryWriter* w) { w->SetMeta(EdgeToJson(e)); };
  def.load = [](const CacheEntry& e) { return EdgeFromJson(e.meta()); };
  ItemStage<Edge> items(ctx_, def);
  items.Run();
  std::vector<Edge> edges;
  edges.reserve(candidates.size());
  for (size_t k = 0; k < candidates.size(); ++k) {
    // The key names the images, not their place in the session: an entry made by another session with
    // the same frames (a cut or a sub-range of this one) holds its own keyframe numbers.
    Edge e = items.Get(k);
    const size_t fi = keyframes_->frames[candidates[k].match], fj = keyframes_->frames[candidates[k].query];
    e.i = static_cast<int>(fi);
    e.j = static_cast<int>(fj);
    e.t_i = session_->frames[fi].t;
    e.t_j = session_->frames[fj].t;
    edges.push_back(std::move(e));
  }
  result = Decide(candidates, edges);
  result.keyframes = keyframes_->frames;
  return result;
}

}  // namespace recon
