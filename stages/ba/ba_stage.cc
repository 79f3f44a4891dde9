#include "stages/ba/ba_stage.h"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <set>

#include "pipeline/core/depth_noise.h"
#include "pipeline/stage/cached_item.h"
#include "stages/ba/bundle_adjustment.h"
#include "stages/optimisation/anchoring.h"

namespace recon {

void BaOptions::Describe(OptionVisitor& v) {
  v.Field("mode", &mode,
          OneOf({"off", "local", "global", "both"})
              .Doc("off | local (overlapping windows along the session) | "
                   "global (all keyframes) | both"));
  v.Field("window", &window, Range(2, 100000).Doc("keyframes per local window (windows overlap by half)"));
  v.Field("covisible", &covisible, Range(1, 100).Doc("following keyframes each keyframe is matched with"));
  v.Field("match_radius", &match_radius, Range(0.5, 1000).Doc("px: matches within this of the predicted position"));
  v.Field("pixel_sigma", &pixel_sigma, Range(0, 100).OpenMin().Doc("px, keypoint noise at pyramid level 0"));
  v.Field("depth_residual", &depth_residual, Any().Doc("also weigh the measured depth (Kinect noise model)"));
  v.Field("min_observations", &min_observations,
          Range(3, 100000).Doc("landmark observations a keyframe needs (fewer: "
                               "held in the probe; median below: not run)"));
  v.Field("rounds", &rounds, Range(1, 10).Doc("solves per problem, chi2 outliers removed between them"));
  v.Field("max_iterations", &max_iterations, Range(1, 10000).Doc("Levenberg-Marquardt iterations per solve"));
}

void BaOptions::Check() const { CheckSpecs(*this); }

namespace {

constexpr double kChi2Median6 = 5.348;  // median of chi2 with 6 degrees of freedom
constexpr double kChi2P95_6 = 12.592;   // its 95th percentile

struct Computed {
  std::vector<Eigen::Isometry3d> poses;
  nlohmann::json summary;
};

nlohmann::json ReportToJson(const BaReport& r) {
  return {{"ok", r.ok},
          {"message", r.message},
          {"poses", r.poses},
          {"landmarks", r.landmarks},
          {"observations", r.observations},
          {"outliers", r.outliers},
          {"reprojection_rms_before_px", r.rms_before_px},
          {"reprojection_rms_after_px", r.rms_after_px},
          {"depth_rms_before_m", r.depth_rms_before_m},
          {"depth_rms_after_m", r.depth_rms_after_m},
          {"iterations", r.iterations}};
}

}  // namespace

BaStage::BaStage(RunContext* ctx, const BaInputs& in, const BaConfig& config)
    : ctx_(ctx), features_(&in.features), odometry_(&in.odometry), optimisation_(&in.optimisation), config_(config) {}

BaResult BaStage::Run() {
  const auto start = std::chrono::steady_clock::now();
  const PoseGraph& graph = optimisation_->graph;
  BaResult result;
  for (const PoseGraphNode& n : graph.nodes) {
    result.keyframes.push_back(n.id);
    result.poses.push_back(n.world_from_cam);
  }
  // The loops the optimisation kept (pruned ones are wrong or too uncertain to
  // match across).
  std::set<size_t> pruned;
  for (const auto& e : optimisation_->summary.value("pruned_edges", nlohmann::json::array()))
    pruned.insert(e.get<size_t>());
  const auto index = graph.IndexById();
  std::vector<std::pair<int, int>> pairs;
  const int n = static_cast<int>(graph.nodes.size());
  for (int a = 0; a < n; ++a)
    for (int d = 1; d <= config_.ba.covisible && a + d < n; ++d) pairs.push_back({a, a + d});
  for (size_t e = 0; e < graph.edges.size(); ++e) {
    const PoseGraphEdge& edge = graph.edges[e];
    if (edge.type != "loop" || pruned.count(e)) continue;
    const int a = static_cast<int>(index.at(edge.i)), b = static_cast<int>(index.at(edge.j));
    if (std::abs(a - b) > config_.ba.covisible) pairs.push_back({std::min(a, b), std::max(a, b)});
  }

  SequentialStats stats(ctx_, kName, kVersion);
  KeyBuilder kb(kName, kVersion);
  kb.Options(CanonicalOf(config_.ba))
      .Value("matching", CanonicalOf(config_.matching))
      .Value("scale_factor", fmt::format("{:.17g}", config_.scale_factor))
      .Value("intrinsics", IntrinsicsKeyText(features_->intrinsics()))
      .Value("graph", WriteG2o(graph))
      .Value("pruned", nlohmann::json(pruned).dump());
  for (int id : result.keyframes) kb.Input(fmt::format("features_{}", id), features_->key(static_cast<size_t>(id)));
  const StageKey key = MakeKey(kb);
  stats.Add(key.digest, "keyframe bundle adjustment");

  const auto compute = [&]() {
    Computed out{result.poses, {{"mode", config_.ba.mode}, {"keyframes", n}}};
    if (config_.ba.mode == "off" || n < 2) {
      out.summary["ran"] = false;
      out.summary["reason"] = config_.ba.mode == "off" ? "ba.mode is off" : "fewer than two keyframes";
      return out;
    }
    const Intrinsics& K = features_->intrinsics();
    std::vector<FrameFeatures> features;
    std::vector<size_t> counts;
    for (int id : result.keyframes) {
      features.push_back(features_->Get(static_cast<size_t>(id)));
      counts.push_back(features.back().size());
    }
    // Matches between covisible keyframes (consecutive pairs first: they win
    // conflicts), then loops.
    std::vector<KeyframeMatches> matches(pairs.size());
    ctx_->ParallelFor(pairs.size(), [&](size_t k) {
      const auto [a, b] = pairs[k];
      const Eigen::Isometry3d b_from_a = result.poses[b].inverse() * result.poses[a];
      matches[k].a = a;
      matches[k].b = b;
      for (const Match& m :
           MatchInWindow(features[a], features[b], b_from_a, K, config_.ba.match_radius, config_.matching))
        matches[k].features.push_back({m.a, m.b});
    });
    const Tracks tracks = BuildTracks(counts, matches);
    // Landmarks start at the mean of their observations' back-projected depths
    // under the optimised poses; a track without any depth is left out (no
    // triangulation for RGB-D).
    BaProblem problem;
    problem.K = K;
    problem.poses = result.poses;
    for (const auto& track : tracks.tracks) {
      Eigen::Vector3d sum = Eigen::Vector3d::Zero();
      int with_depth = 0;
      for (const auto& [k, f] : track)
        if (features[k].has_depth[f]) sum += result.poses[k] * features[k].points[f].cast<double>(), ++with_depth;
      if (with_depth == 0) continue;
      const int landmark = static_cast<int>(problem.landmarks.size());
      problem.landmarks.push_back(sum / with_depth);
      for (const auto& [k, f] : track) {
        BaObservation o;
        o.keyframe = k;
        o.landmark = landmark;
        const Keypoint& kp = features[k].keypoints[f];
        o.pixel = Eigen::Vector2d(kp.x, kp.y);
        o.pixel_sigma = config_.ba.pixel_sigma * std::pow(config_.scale_factor, kp.octave);
        if (features[k].has_depth[f]) {
          o.depth = features[k].points[f].z();
          o.depth_sigma = config_.ba.depth_noise.Sigma(o.depth);
        }
        problem.observations.push_back(o);
      }
    }
    problem.inlier.assign(problem.observations.size(), 1);
    const BaProblem initial = problem;
    BaSolveOptions solve;
    solve.rounds = config_.ba.rounds;
    solve.max_iterations = config_.ba.max_iterations;
    solve.depth = config_.ba.depth_residual;
    out.summary["tracks"] = tracks.tracks.size();
    out.summary["matches_refused"] = tracks.refused;
    out.summary["keyframe_pairs"] = pairs.size();
    const std::vector<uint8_t> all_landmarks(problem.landmarks.size(), 1);
    // A keyframe that sees few landmarks is held at its pose-graph pose: a
    // handful of observations leaves directions of its pose unconstrained, and
    // the adjustment would drift along them.
    std::vector<uint8_t> observable(n, 0);
    {
      std::vector<int> count(n, 0);
      for (const BaObservation& o : problem.observations) ++count[o.keyframe];
      int held = 0;
      for (int k = 0; k < n; ++k) {
        observable[k] = count[k] >= config_.ba.min_observations;
        held += !observable[k];
      }
      out.summary["keyframes_held"] = held;
      // A session whose features hardly recur between keyframes (textureless
      // scenes, blurred or compressed colour: the 3D registration carried the
      // odometry) gives landmarks too few to correct the pose graph with: the
      // adjustment would only add their noise.
      std::vector<int> sorted = count;
      std::sort(sorted.begin(), sorted.end());
      const int median = sorted[sorted.size() / 2];
      out.summary["median_observations_per_keyframe"] = median;
      if (median < config_.ba.min_observations) {
        out.summary["ran"] = false;
        out.summary["reason"] = fmt::format(
            "median {} landmark observations per keyframe, below "
            "ba.min_observations {}",
            median, config_.ba.min_observations);
        return out;
      }
    }
    // The pose graph's edges stay as relative-pose factors, each with its
    // information scaled by the error the edges actually have: a first, pure
    // bundle adjustment (landmarks only, the weakly observed keyframes held)
    // measures every odometry edge between two keyframes it moved, and the
    // median chi2 of those against chi2(6)'s median says how over- (or under-)
    // confident the registration's information is on this session.
    std::vector<BaPoseEdge> edges;
    std::vector<uint8_t> calibrating;  // per edge: odometry between two
                                       // keyframes the probe adjusted
    for (size_t e = 0; e < graph.edges.size(); ++e) {
      const PoseGraphEdge& g = graph.edges[e];
      const bool kept = g.type == "odometry" || g.type == "broken" || (g.type == "loop" && !pruned.count(e));
      if (!kept) continue;
      const int a = static_cast<int>(index.at(g.i)), b = static_cast<int>(index.at(g.j));
      edges.push_back({a, b, g.T_i_j, g.information});
      calibrating.push_back(g.type == "odometry" && a > 0 && observable[a] && observable[b]);
    }
    double scale = 1;  // information divided by this
    {
      BaProblem probe = problem;
      std::vector<uint8_t> free = observable;
      free[0] = 0;
      const BaReport r = SolveBundle(solve, free, all_landmarks, &probe);
      std::vector<double> chi2;
      for (size_t e = 0; e < edges.size(); ++e)
        if (calibrating[e] && r.ok) chi2.push_back(PoseEdgeChi2(probe, edges[e]));
      nlohmann::json cal = {{"edges", chi2.size()}};
      if (chi2.size() >= 3) {
        std::sort(chi2.begin(), chi2.end());
        const double median = chi2[chi2.size() / 2];
        scale = std::max(median / kChi2Median6, 1e-3);
        cal["median_chi2"] = median;
      } else {
        cal["note"] =
            "fewer than 3 odometry edges between adjusted keyframes: "
            "information kept as registered";
      }
      cal["information_scale"] = 1 / scale;
      out.summary["calibration"] = cal;
    }
    for (BaPoseEdge& e : edges) e.information /= scale;
    problem.edges = edges;
    std::fill(observable.begin(), observable.end(),
              1);  // the edges constrain every keyframe now
    // Local windows: each window's keyframes and the landmarks they see are
    // adjusted, the other keyframes that see those landmarks are held (the
    // first keyframe always is: the gauge).
    if (config_.ba.mode == "local" || config_.ba.mode == "both") {
      const int w = config_.ba.window, stride = std::max(1, w / 2);
      nlohmann::json windows = nlohmann::json::array();
      size_t outliers = 0;
      for (int first = 0; first < n - 1; first += stride) {
        const int last = std::min(n, first + w);
        std::vector<uint8_t> free(n, 0), landmarks(problem.landmarks.size(), 0);
        for (int k = std::max(first, 1); k < last; ++k) free[k] = observable[k];
        for (const BaObservation& o : problem.observations)
          if (o.keyframe >= first && o.keyframe < last) landmarks[o.landmark] = 1;
        const BaReport r = SolveBundle(solve, free, landmarks, &problem);
        outliers += r.outliers;
        windows.push_back({{"first", first},
                           {"last", last - 1},
                           {"rms_before_px", r.rms_before_px},
                           {"rms_after_px", r.rms_after_px},
                           {"outliers", r.outliers},
                           {"ok", r.ok}});
        if (last == n) break;
      }
      out.summary["local"] = {{"windows", windows.size()}, {"outliers", outliers}, {"per_window", windows}};
    }
    if (config_.ba.mode == "global" || config_.ba.mode == "both") {
      std::vector<uint8_t> free = observable;
      free[0] = 0;
      out.summary["global"] = ReportToJson(SolveBundle(solve, free, all_landmarks, &problem));
    }
    // The whole problem's figures at the end, against its start (the pose
    // graph's poses and the landmarks' back-projections), over the same
    // observations: those kept.
    {
      const BaProblem& before = initial;
      size_t kept = 0;
      double px_before = 0, px_after = 0;
      for (size_t k = 0; k < problem.observations.size(); ++k) {
        if (!problem.inlier[k]) continue;
        double e0 = 0, e1 = 0;
        ObservationChi2(before, problem.observations[k], false, &e0);
        ObservationChi2(problem, problem.observations[k], false, &e1);
        if (e0 > 1e8 || e1 > 1e8) continue;
        px_before += e0 * e0, px_after += e1 * e1, ++kept;
      }
      std::vector<int> per_keyframe(n, 0);
      for (size_t k = 0; k < problem.observations.size(); ++k)
        if (problem.inlier[k]) ++per_keyframe[problem.observations[k].keyframe];
      out.summary["observations_per_keyframe"] = per_keyframe;
      out.summary["ran"] = true;
      out.summary["landmarks"] = problem.landmarks.size();
      out.summary["observations"] = problem.observations.size();
      out.summary["outliers"] = problem.observations.size() - kept;
      out.summary["reprojection_rms_before_px"] = kept ? std::sqrt(px_before / kept) : 0.0;
      out.summary["reprojection_rms_after_px"] = kept ? std::sqrt(px_after / kept) : 0.0;
    }
    // The edges' Mahalanobis distances at the end (calibrated information),
    // against chi2(6).
    {
      std::vector<double> chi2;
      for (const BaPoseEdge& e : problem.edges) chi2.push_back(PoseEdgeChi2(problem, e));
      std::sort(chi2.begin(), chi2.end());
      if (!chi2.empty())
        out.summary["edge_chi2"] = {{"count", chi2.size()},
                                    {"median", chi2[chi2.size() / 2]},
                                    {"p95", chi2[std::min(chi2.size() - 1, chi2.size() * 95 / 100)]},
                                    {"chi2_6_median", kChi2Median6},
                                    {"chi2_6_p95", kChi2P95_6}};
    }
    out.poses = problem.poses;
    return out;
  };
  const Computed c = GetOrCompute<Computed>(
      ctx_, kName, kVersion, key, compute,
      [](const Computed& v, EntryWriter* w) {
        nlohmann::json poses = nlohmann::json::array();
        for (const Eigen::Isometry3d& T : v.poses) poses.push_back(IsometryToJson(T));
        w->AddFile("poses.json", poses.dump());
        w->SetMeta(v.summary);
      },
      [&](const CacheEntry& e) {
        Computed v;
        for (const auto& p : nlohmann::json::parse(e.File("poses.json"))) v.poses.push_back(IsometryFromJson(p));
        if (v.poses.size() != result.poses.size()) throw std::runtime_error("wrong number of poses");
        v.summary = e.meta();
        return v;
      },
      &stats);
  result.poses = c.poses;
  result.summary = c.summary;

  std::map<int, size_t> position;  // session frame -> index into the trajectory
  for (size_t k = 0; k < odometry_->frames.size(); ++k) position[static_cast<int>(odometry_->frames[k])] = k;
  std::vector<KeyframeCorrection> corrections;
  for (size_t k = 0; k < graph.nodes.size(); ++k)
    corrections.push_back({position.at(graph.nodes[k].id), graph.nodes[k].world_from_cam, result.poses[k]});
  // A session the adjustment did not run on keeps the pose graph's trajectory
  // exactly.
  result.trajectory = result.summary.value("ran", false) ? AnchorToKeyframes(optimisation_->trajectory, corrections)
                                                         : optimisation_->trajectory;

  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  stats.Finish(seconds);
  StageStats& s = ctx_->Stats(kName);
  std::lock_guard<std::mutex> lock(ctx_->stats_mutex());
  s.summary = result.summary;
  s.summary["seconds"] = seconds;
  return result;
}

}  // namespace recon
