#include "stages/registration/registration_stage.h"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>

#include "pipeline/core/error.h"
#include "pipeline/stage/cached_item.h"
#include "stages/registration/imu_prediction.h"
#include "stages/registration/pair_vote.h"

namespace recon {
namespace {

// Re-orthonormalises a pose's rotation.
void MakeRigid(Eigen::Isometry3d* T) {
  T->linear() = Eigen::Quaterniond(T->linear()).normalized().toRotationMatrix();
}

// T scaled along its own twist (approximately: angle and translation scaled by s).
Eigen::Isometry3d ScaleMotion(const Eigen::Isometry3d& T, double s) {
  const Eigen::AngleAxisd aa(T.linear());
  Eigen::Isometry3d out = Eigen::Isometry3d::Identity();
  out.linear() = Eigen::AngleAxisd(aa.angle() * s, aa.axis()).toRotationMatrix();
  out.translation() = T.translation() * s;
  return out;
}

std::string PredictionText(const std::optional<PosePrediction>& p) {
  if (!p) return "none";
  std::string out = p->source;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) out += fmt::format(";{:.17g}", p->T_i_j.matrix()(r, c));
  return out;
}

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v.size() % 2 ? v[v.size() / 2] : 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
}

}  // namespace

void RegistrationOptions::Describe(OptionVisitor& v) {
  v.Field("mode", &mode,
          OneOf({"auto", "2d", "3d", "combined"})
              .Doc("auto (combined; 2d for stereo sessions) | 2d (ORB + RANSAC) | 3d (global registration + ICP) | "
                   "combined"));
  v.Field("prediction", &prediction,
          OneOf({"auto", "imu", "motion", "none"}).Doc("pose prediction: auto (imu with a gyro, else motion) | imu | motion | none"));
  v.Field("window_matching", &window_matching, Any().Doc("match within the predicted window (else brute force)"));
  v.Field("second_neighbour", &second_neighbour,
          OneOf({"on_failure", "always", "never"}).Doc("also register (i, i+2): on_failure | always | never"));
  v.Field("fusion", &fusion,
          OneOf({"auto", "vote", "none"})
              .Doc("auto (vote when the session has a gyro) | vote (2d, 3d, IMU trust vote) | none (vision only)"));
  v.Field("broken_sigma_translation", &broken_sigma_translation,
          Range(1e-3, 100).Doc("m, std of a bridged (broken) edge's translation"));
  v.Field("broken_sigma_rotation_rad", &broken_sigma_rotation_rad,
          Range(1e-3, 10).Doc("rad, std of a bridged (broken) edge's rotation").RenamedFrom("broken_sigma_rotation"));
  v.Field("gravity_window", &gravity_window, Range(0.01, 60).Doc("s of IMU data averaged for the initial gravity"));
  v.Field("seed", &seed, Range(0, 2147483647).Doc("RANSAC seed: part of every pair's key, which seeds its samples"));
  refine.Describe(v);
  v.Field("agree_translation", &combine.agree_translation,
          Range(0, 10).Doc("m: 2d and 3d estimates closer than this (and agree_rotation_deg) agree"));
  v.Field("agree_rotation_deg", &combine.agree_rotation_deg,
          Range(0, 180).Doc("degrees, see agree_translation").RenamedFrom("agree_rotation"));
  v.Field("fuse", &combine.fuse, Any().Doc("agreeing 2d and 3d estimates: fuse by information (else take 3d)"));
  v.Field("calibrate_2d", &combine.calibrate_2d,
          Any().Doc("fused pairs: grow the 2d covariance by the session's 2d-3d disagreement factor (>= 1)"));
  v.Field("variance_factor_3d", &combine.variance_factor_3d,
          Range(1e-6, 1e6).Doc("calibration factor of the 3d covariance in the re-fusion (measured on synthetic data)"));
  v.Field("calibration_min_pairs", &combine.calibration_min_pairs,
          Range(1, 1e6).Doc("agreeing pairs needed to calibrate; fewer: factor 1"));
}

void RegistrationOptions::Check() const { CheckSpecs(*this); }

RegistrationStage::RegistrationStage(RunContext* ctx, const RegistrationInputs& in, const RegistrationConfig& config)
    : ctx_(ctx), session_(&in.session), features_(&in.features), clouds_(&in.clouds), options_(config.registration),
      match_(config.matching), ransac_(config.ransac), global_(config.global), icp_(config.icp),
      fusion_(config.fusion) {
  const SessionInfo& session = in.session;
  options_.mode = ResolvedMode(options_, session);  // keyed as resolved: auto is combined's key for RGB-D
  const RegistrationOptions& options = options_;
  canonical_ = CanonicalOf(options) + "|" + CanonicalOf(match_) + "|" + CanonicalOf(ransac_);
  if (Uses3d(options)) canonical_ += "|" + CanonicalOf(global_) + "|" + CanonicalOf(icp_);
  if (options.prediction == "imu" && session.imu.empty())
    throw ConfigError("registration.prediction is 'imu' but the session has no IMU data (" + session.dir.string() + ")");
  // auto takes the IMU only with a gyro: without one the rotation is the motion model's anyway, and the
  // accelerometer's translation term, which removes gravity in the declared frame, drives a bridged
  // stretch metres off when the accelerometer is not mounted as declared (docs/registration.md).
  use_imu_ = !session.imu.empty() &&
             (options.prediction == "imu" || (options.prediction == "auto" && session.imu_has_gyro));
  fuse_ = Fuses(options, session);
  if (fuse_) {
    fusion_.imu.Check();
    fusion_.calibration.Check();
    fusion_.vote.Check();
  }
  // The IMU options reach a pair's result only through its prediction, which is in the pair's key.
}

std::optional<PosePrediction> RegistrationStage::Predict(size_t from, size_t to) const {
  if (options_.prediction == "none") return std::nullopt;
  const auto& frames = features_->frames();
  const double t_from = session_->frames[frames[from]].t;
  const double t_to = session_->frames[frames[to]].t;
  // Constant velocity: the motion of the last pair before `from`, scaled to this time step.
  std::optional<PosePrediction> motion;
  if (from >= 1) {
    const double t_prev = session_->frames[frames[from - 1]].t;
    const Eigen::Isometry3d last = poses_[from - 1].inverse() * poses_[from];
    motion = PosePrediction{ScaleMotion(last, (t_to - t_from) / std::max(t_from - t_prev, 1e-6)), "motion"};
  }
  if (use_imu_) {
    ImuState state;
    state.world_from_cam = poses_[from];
    state.velocity = velocities_[from];
    state.gravity = gravity_;
    const Eigen::Matrix3d fallback = motion ? Eigen::Matrix3d(motion->T_i_j.linear()) : Eigen::Matrix3d::Identity();
    const ImuPrediction p = PredictWithImu(session_->imu, session_->imu_has_gyro, t_from, t_to, state,
                                           session_->cam_from_imu, fallback);
    if (p.ok) return PosePrediction{p.T_i_j, session_->imu_has_gyro ? "imu" : "imu_accel+motion"};
  }
  return motion;
}

Edge RegistrationStage::Pair(size_t a, size_t b, const std::optional<PosePrediction>& prediction,
                             SequentialStats* stats) {
  const auto& frames = features_->frames();
  KeyBuilder kb(kName, kVersion);
  kb.Options(canonical_)
      .Value("camera", IntrinsicsKeyText(features_->intrinsics()))
      .Input("features_i", features_->key(frames[a]))
      .Input("features_j", features_->key(frames[b]))
      .Value("prediction", PredictionText(prediction));
  const bool with_3d = Uses3d(options_) && clouds_->Has(frames[a]) && clouds_->Has(frames[b]);
  if (with_3d) kb.Input("cloud_i", clouds_->key(frames[a])).Input("cloud_j", clouds_->key(frames[b]));
  const StageKey key = MakeKey(kb);
  const std::string label = fmt::format("pair {}-{}", frames[a], frames[b]);
  stats->Add(key.digest, label);
  const int fi = static_cast<int>(frames[a]), fj = static_cast<int>(frames[b]);
  Edge edge = GetOrCompute<Edge>(
      ctx_, kName, kVersion, key,
      [&]() {
        const FrameTimer timer(ctx_, kName, frames[b]);
        nlohmann::json timing = {{"pair", label}};
        Edge e2d;
        if (options_.mode != "3d" || !with_3d) {
          Register2DResult r = Register2D(features_->Get(frames[a]), features_->Get(frames[b]),
                                          features_->intrinsics(), prediction, options_.window_matching, match_,
                                          ransac_, options_.refine, key.digest.low);
          match_ms_.push_back(r.match_ms);
          ransac_ms_.push_back(r.ransac_ms);
          timing["match_ms"] = r.match_ms;
          timing["ransac_ms"] = r.ransac_ms;
          e2d = r.edge;
        }
        Edge selected = e2d;
        if (with_3d) {
          const CloudFeatures ci = clouds_->Get(frames[a]), cj = clouds_->Get(frames[b]);
          // The 3D path starts from the 2D estimate when there is one; otherwise from global
          // registration (a motion-model guess can be far off, and ICP from it may settle in a wrong
          // minimum that still passes its gates), or from the IMU prediction.
          std::optional<PosePrediction> init;
          if (e2d.ok) init = PosePrediction{e2d.T_i_j, "2d"};
          else if (prediction && prediction->source == "imu") init = prediction;
          Register3DResult r3 = Register3D(ci, cj, init, options_.mode == "3d", global_, icp_, key.digest.high);
          global_ms_.push_back(r3.global_ms);
          icp_ms_.push_back(r3.icp_ms);
          timing["global_ms"] = r3.global_ms;
          timing["icp_ms"] = r3.icp_ms;
          selected = options_.mode == "3d" ? r3.edge : CombineEstimates(e2d, r3.edge, ci, cj, options_.combine);
        }
        timings_.push_back(timing);
        selected.i = fi;
        selected.j = fj;
        selected.t_i = session_->frames[frames[a]].t;
        selected.t_j = session_->frames[frames[b]].t;
        return selected;
      },
      [](const Edge& e, EntryWriter* w) { w->SetMeta(EdgeToJson(e)); },
      [](const CacheEntry& e) { return EdgeFromJson(e.meta()); }, stats);
  // The key names the images, not their place in the session: an entry made by another session with
  // the same frames (a cut or a sub-range of this one) holds its own frame numbers.
  edge.i = fi;
  edge.j = fj;
  edge.t_i = session_->frames[frames[a]].t;
  edge.t_j = session_->frames[frames[b]].t;
  return edge;
}

Edge RegistrationStage::Bridge(size_t k, const Edge& failed, const std::optional<PosePrediction>& prediction) const {
  const auto& frames = features_->frames();
  Edge broken;
  broken.i = static_cast<int>(frames[k - 1]);
  broken.j = static_cast<int>(frames[k]);
  broken.t_i = failed.t_i;
  broken.t_j = failed.t_j;
  broken.type = "broken";
  broken.method = prediction ? prediction->source : "identity";
  broken.ok = true;
  broken.reason = "registration failed (" + failed.reason + "); bridged by the " +
                  (prediction ? prediction->source + " prediction" : "identity (no prediction)");
  broken.T_i_j = prediction ? prediction->T_i_j : Eigen::Isometry3d::Identity();
  broken.information = broken_info_;
  return broken;
}

void RegistrationStage::SettleStep(size_t k) {
  // Products of many relative poses drift off SO(3) by round-off, and a chain bridged by IMU
  // predictions multiplies T_i_j computed through an inverse that assumes an exact rotation: the
  // error then grows ~2x per frame (NaN poses after a 1.2 s blackout). Keep the chain exactly rigid.
  MakeRigid(&poses_[k]);
  const auto& frames = features_->frames();
  const double dt = session_->frames[frames[k]].t - session_->frames[frames[k - 1]].t;
  velocities_[k] = (poses_[k].translation() - poses_[k - 1].translation()) / std::max(dt, 1e-6);
}

void RegistrationStage::RunVisionOnly(SequentialStats* stats) {
  const auto& frames = features_->frames();
  std::vector<size_t> from(frames.size(), 0);  // the frame index each chain step starts from
  for (size_t k = 1; k < frames.size(); ++k) {
    from[k] = k - 1;
    const auto prediction = Predict(k - 1, k);
    Edge edge = Pair(k - 1, k, prediction, stats);
    edges_.push_back(edge);
    const bool try_second = k >= 2 && (options_.second_neighbour == "always" ||
                                       (options_.second_neighbour == "on_failure" && !edge.ok));
    std::optional<Edge> second;
    if (try_second) {
      // Predicted from frame k-2, composing the prediction of (k-1, k) when there is one.
      std::optional<PosePrediction> p2;
      if (prediction)
        p2 = PosePrediction{poses_[k - 2].inverse() * poses_[k - 1] * prediction->T_i_j, prediction->source};
      second = Pair(k - 2, k, p2, stats);
      edges_.push_back(*second);
    }
    if (edge.ok) {
      poses_[k] = poses_[k - 1] * edge.T_i_j;
      odometry_.push_back(edge);
    } else {
      ++failed_;
      if (second && second->ok) {
        ++stepped_;
        from[k] = k - 2;
        poses_[k] = poses_[k - 2] * second->T_i_j;
        odometry_.push_back(*second);
      } else {
        ++bridged_;
        odometry_.push_back(Bridge(k, edge, prediction));
        poses_[k] = poses_[k - 1] * odometry_.back().T_i_j;
      }
    }
    SettleStep(k);
  }
  if (options_.mode == "combined" && options_.combine.fuse && options_.combine.calibrate_2d) {
    // The 2D information is calibrated against the 3D one over the whole session, then every agreeing
    // pair is fused again and the chain recomposed. The predictions that guided matching came from
    // the uncalibrated chain; they are inputs of the cached pairs, so a re-run gives the same result.
    std::vector<AgreeingPair> agreeing;
    for (const Edge& e : odometry_)
      if (const auto p = AgreeingPairOf(e)) agreeing.push_back(*p);
    calibration_ = Calibrate2dVariance(agreeing, options_.combine.variance_factor_3d,
                                       static_cast<size_t>(std::max(1, options_.combine.calibration_min_pairs)));
    // A measured excess re-fuses. With too few agreeing pairs to check the 2D information at all
    // (fr3/cabinet: 6 of 57), agreeing pairs take their 3D estimate alone: the unchecked 2D
    // information (~40x too small a variance on real data) held them rigid in the pose graph.
    // Otherwise (bias, already consistent) they keep the fusion of the model informations.
    const bool refuse = calibration_.factor > 1, three_d = calibration_.too_few;
    if (refuse || three_d) {
      const double f2 = calibration_.factor, f3 = options_.combine.variance_factor_3d;
      const auto update = [&](Edge* e) { refuse ? RefuseCombined(f2, f3, e) : UseThreeDOfAgreement(e); };
      for (Edge& e : edges_) update(&e);
      for (size_t k = 1; k < frames.size(); ++k) {
        update(&odometry_[k - 1]);
        poses_[k] = poses_[from[k]] * odometry_[k - 1].T_i_j;
        SettleStep(k);
      }
    }
  }
}

void RegistrationStage::RunFused(SequentialStats* stats) {
  const auto& frames = features_->frames();
  const auto time = [&](size_t k) { return session_->frames[frames[k]].t; };
  imu_odometry_ = std::make_unique<ImuOdometry>(*session_, fusion_.imu, fusion_.calibration, gravity_);
  imu_odometry_->AddFrame(time(0), poses_[0], poses_[0], false, ImuPairEstimate());
  // The vision-only chain the IMU is calibrated against (bridged like the chain where vision failed).
  std::vector<Eigen::Isometry3d, Eigen::aligned_allocator<Eigen::Isometry3d>> vision(frames.size(), poses_[0]);
  double last_vision_t = time(0);
  // The chain step from `edge` as decided: vision-based steps carry the vote's fused estimate.
  const auto step_from = [](const Edge& edge, const PairDecision& d) {
    Edge out = edge;
    out.ok = true;
    out.T_i_j = d.vote.T_i_j;
    out.information = d.vote.information;
    std::string used;
    for (const std::string& u : d.vote.used) used += (used.empty() ? "" : "+") + u;
    out.method = "vote:" + used;
    return out;
  };
  for (size_t k = 1; k < frames.size(); ++k) {
    const ImuPairEstimate imu = imu_odometry_->Relative(k - 1, time(k));
    std::optional<PosePrediction> prediction =
        imu.ok ? std::optional<PosePrediction>(PosePrediction{imu.T_i_j, "imu"}) : Predict(k - 1, k);
    Edge edge = Pair(k - 1, k, prediction, stats);
    const PairDecision decision = DecidePair(edge, imu, time(k) - last_vision_t, fusion_.vote);
    RecordDecision(decision, imu, &edge);
    ++vote_rules_[decision.vote.rule];
    edges_.push_back(edge);
    const bool try_second = k >= 2 && (options_.second_neighbour == "always" ||
                                       (options_.second_neighbour == "on_failure" && !decision.uses_vision));
    std::optional<Edge> second;
    std::optional<PairDecision> second_decision;
    ImuPairEstimate imu2;
    if (try_second) {
      imu2 = imu_odometry_->Relative(k - 2, time(k));
      std::optional<PosePrediction> p2;
      if (imu2.ok) p2 = PosePrediction{imu2.T_i_j, "imu"};
      else if (prediction) p2 = PosePrediction{poses_[k - 2].inverse() * poses_[k - 1] * prediction->T_i_j, prediction->source};
      second = Pair(k - 2, k, p2, stats);
      second_decision = DecidePair(*second, imu2, time(k) - last_vision_t, fusion_.vote);
      RecordDecision(*second_decision, imu2, &*second);
      edges_.push_back(*second);
    }
    bool trusted = false;
    const ImuPairEstimate* imu_used = &imu;
    if (decision.uses_vision) {
      odometry_.push_back(step_from(edge, decision));
      poses_[k] = poses_[k - 1] * odometry_.back().T_i_j;
      vision[k] = vision[k - 1] * decision.vision_T_i_j;
      trusted = decision.trusted;
      last_vision_t = time(k);
    } else {
      ++failed_;
      if (second_decision && second_decision->uses_vision) {
        ++stepped_;
        odometry_.push_back(step_from(*second, *second_decision));
        poses_[k] = poses_[k - 2] * odometry_.back().T_i_j;
        vision[k] = vision[k - 2] * second_decision->vision_T_i_j;
        imu_used = &imu2;
        last_vision_t = time(k);
      } else {
        ++bridged_;
        Edge broken = Bridge(k, edge, prediction);
        if (imu.ok) {
          broken.method = "imu";
          broken.T_i_j = imu.T_i_j;
          broken.information = imu.information;
          broken.reason = fmt::format("vision not trusted (vote {}: {}); bridged by the IMU (preintegrated, with its "
                                      "covariance)",
                                      decision.vote.rule, decision.vote.reason);
        }
        broken.vote = edge.vote;
        odometry_.push_back(broken);
        poses_[k] = poses_[k - 1] * broken.T_i_j;
        vision[k] = vision[k - 1] * broken.T_i_j;
      }
    }
    ImuStep step;
    step.i = static_cast<int>(frames[k - 1]);
    step.j = static_cast<int>(frames[k]);
    step.ok = imu.ok;
    step.T_i_j = imu.T_i_j;
    step.information = imu.information;
    imu_steps_.push_back(step);
    SettleStep(k);
    MakeRigid(&vision[k]);
    imu_odometry_->AddFrame(time(k), poses_[k], vision[k], trusted, *imu_used);
  }
}

std::optional<std::string> RegistrationStage::WhyNotPairwise(const RegistrationOptions& options,
                                                              const SessionInfo& session) {
  // With a prediction, pair (k-1, k) is matched in the window its prediction opens, and the prediction
  // comes from the pairs before it (constant velocity, or the IMU chain): the pair's key and result
  // depend on the whole chain up to it, so a shard could not compute the pairs the full run uses.
  if (options.prediction != "none")
    return fmt::format("registration.prediction is {}: each pair's matching window is predicted from the pairs "
                       "before it, so pairs cannot be registered apart; set registration.prediction=none, or leave "
                       "registration to the full run",
                       options.prediction);
  if (Fuses(options, session))
    return std::string("the session's registration fuses the IMU (registration.fusion), which carries state from "
                       "pair to pair; set registration.fusion=none, or leave registration to the full run");
  return std::nullopt;
}

bool RegistrationStage::Fuses(const RegistrationOptions& options, const SessionInfo& session) {
  // Without a gyro (no IMU, or TUM's accelerometer only) the IMU gives no relative pose (preintegration.h):
  // `vote` then votes 2D against 3D alone, and `auto` leaves such sessions to CombineEstimates (docs/imu.md).
  return options.fusion == "vote" || (options.fusion == "auto" && !session.imu.empty() && session.imu_has_gyro);
}

Odometry RegistrationStage::RunPairs(size_t first, size_t end) {
  if (const auto why = WhyNotPairwise(options_, *session_)) throw UsageError("--pairs: " + *why);
  const auto start = std::chrono::steady_clock::now();
  SequentialStats stats(ctx_, kName, kVersion);
  const auto& frames = features_->frames();
  edges_.clear();
  failed_ = 0;
  for (size_t k = 1; k < frames.size(); ++k) {
    if (frames[k] < first || frames[k] >= end) continue;
    const Edge edge = Pair(k - 1, k, std::nullopt, &stats);
    edges_.push_back(edge);
    failed_ += !edge.ok;
    if (k >= 2 && (options_.second_neighbour == "always" || (options_.second_neighbour == "on_failure" && !edge.ok)))
      edges_.push_back(Pair(k - 2, k, std::nullopt, &stats));
  }
  stats.Finish(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
  StageStats& s = ctx_->Stats(kName);
  std::lock_guard<std::mutex> lock(ctx_->stats_mutex());
  s.failed = failed_;
  s.summary = {{"pairs", edges_.size()}, {"consecutive_failed", failed_}, {"shard", {{"first", first}, {"end", end}}}};
  Odometry out;
  out.edges = edges_;
  out.frames = frames;
  return out;
}

Odometry RegistrationStage::Run() {
  const auto start = std::chrono::steady_clock::now();
  SequentialStats stats(ctx_, kName, kVersion);
  const auto& frames = features_->frames();
  const size_t n = frames.size();
  poses_.assign(n, Eigen::Isometry3d::Identity());
  velocities_.assign(n, Eigen::Vector3d::Zero());
  edges_.clear();
  odometry_.clear();
  imu_steps_.clear();
  vote_rules_.clear();
  failed_ = stepped_ = bridged_ = 0;
  calibration_ = Calibration2d();
  calibration_.reason = "not calibrated (only the combined chain without IMU fusion is)";
  timings_ = nlohmann::json::array();
  if (use_imu_ || fuse_)
    gravity_ = EstimateGravityInCamera(session_->imu, session_->frames[frames[0]].t, options_.gravity_window,
                                       session_->cam_from_imu);
  broken_info_.setZero();
  broken_info_.diagonal() << Eigen::Vector3d::Constant(1.0 / (options_.broken_sigma_translation *
                                                              options_.broken_sigma_translation)),
      Eigen::Vector3d::Constant(1.0 / (options_.broken_sigma_rotation_rad * options_.broken_sigma_rotation_rad));
  if (n > 0) {
    if (fuse_) RunFused(&stats);
    else RunVisionOnly(&stats);
  }
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  stats.Finish(seconds);
  StageStats& s = ctx_->Stats(kName);
  std::lock_guard<std::mutex> lock(ctx_->stats_mutex());
  s.failed = failed_;
  s.summary = {{"pairs", edges_.size()},
               {"consecutive_failed", failed_},
               {"stepped_over", stepped_},
               {"broken", bridged_},
               {"imu_prediction", use_imu_ || fuse_},
               {"fusion", fuse_ ? "vote" : "none"},
               {"calibration_2d",
                {{"variance_factor_2d", calibration_.factor},
                 {"variance_factor_3d", options_.combine.variance_factor_3d},
                 {"agreeing_pairs", calibration_.pairs},
                 {"bias_t2", calibration_.bias_t2},
                 {"reason", calibration_.reason}}},
               {"median_match_ms", Median(match_ms_)},
               {"median_ransac_ms", Median(ransac_ms_)},
               {"median_global_ms", Median(global_ms_)},
               {"median_icp_ms", Median(icp_ms_)},
               {"timings", timings_}};
  if (fuse_) {
    s.summary["vote_rules"] = vote_rules_;
    nlohmann::json cal = nlohmann::json::array();
    for (const ImuCalibration& c : imu_odometry_->calibrations())
      cal.push_back({{"t_begin", c.t_begin}, {"t_end", c.t_end}, {"pairs", c.pairs}, {"gyro_ok", c.gyro_ok},
                     {"gyro_bias", {c.gyro_bias.x(), c.gyro_bias.y(), c.gyro_bias.z()}},
                     {"gravity_ok", c.gravity_ok},
                     {"gravity_world", {c.gravity_world.x(), c.gravity_world.y(), c.gravity_world.z()}},
                     {"gravity_norm_estimated", c.gravity_norm_estimated}, {"reason", c.reason}});
    s.summary["imu_calibration"] = cal;
  }
  for (const Edge& e : edges_)
    if (!e.ok) s.failures.push_back({static_cast<size_t>(e.j), fmt::format("pair {}-{}", e.i, e.j), e.reason});

  Odometry out;
  out.edges = edges_;
  out.chain = odometry_;
  out.frames = frames;
  for (size_t k = 0; k < poses_.size(); ++k) out.trajectory.push_back({session_->frames[frames[k]].t, poses_[k]});
  out.fused = fuse_;
  out.imu_steps = imu_steps_;
  return out;
}

}  // namespace recon
