#include "stages/optimisation/optimisation_stage.h"

#include <fmt/format.h>

#include <chrono>
#include <cmath>
#include <algorithm>
#include <map>
#include <optional>

#include "pipeline/core/rigid.h"
#include "pipeline/stage/cached_item.h"
#include "stages/imu/accel_alignment.h"
#include "stages/imu/preintegration.h"
#include "stages/optimisation/anchoring.h"

namespace recon {
namespace {

Eigen::Matrix<double, 6, 6> Covariance(const Information6& info) {
  // A weakly observed direction (information ~0) becomes a large but finite variance.
  const Information6 regular = info + 1e-9 * Information6::Identity();
  return regular.ldlt().solve(Information6::Identity());
}

Eigen::Isometry3d ComposeChain(const std::vector<Eigen::Isometry3d>& chain) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  for (const Eigen::Isometry3d& s : chain) T = T * s;
  return T;
}

}  // namespace

Information6 ComposeInformation(const std::vector<Eigen::Isometry3d>& chain, const std::vector<Information6>& info) {
  // T = T_1 ... T_n; perturbing T_k on the right moves T by Exp(Ad(T_{k+1..n}^-1) d) on the right.
  Eigen::Matrix<double, 6, 6> sigma = Eigen::Matrix<double, 6, 6>::Zero();
  Eigen::Isometry3d after = Eigen::Isometry3d::Identity();  // T_{k+1} ... T_n
  for (size_t k = chain.size(); k-- > 0;) {
    const Eigen::Matrix<double, 6, 6> A = AdjointSE3(after.inverse());
    sigma += A * Covariance(info[k]) * A.transpose();
    after = chain[k] * after;
  }
  sigma = 0.5 * (sigma + sigma.transpose());
  const Information6 out = sigma.ldlt().solve(Information6::Identity());
  return 0.5 * (out + out.transpose());
}

namespace {
SpanEdge ComposeSpan(const Odometry& odometry, const std::map<int, size_t>& position,
                     const std::map<int, const Edge*>& ending, int a, int b);
}  // namespace

std::vector<SpanEdge> ComposeSpans(const Odometry& odometry, const std::vector<size_t>& keyframes) {
  std::map<int, size_t> position;  // session frame -> index into the trajectory
  for (size_t k = 0; k < odometry.frames.size(); ++k) position[static_cast<int>(odometry.frames[k])] = k;
  std::map<int, const Edge*> ending;  // the chain edge ending at each frame
  for (const Edge& e : odometry.chain) ending[e.j] = &e;
  std::vector<SpanEdge> spans;
  for (size_t n = 1; n < keyframes.size(); ++n)
    spans.push_back(ComposeSpan(odometry, position, ending, static_cast<int>(keyframes[n - 1]),
                                static_cast<int>(keyframes[n])));
  return spans;
}

namespace {
SpanEdge ComposeSpan(const Odometry& odometry, const std::map<int, size_t>& position,
                     const std::map<int, const Edge*>& ending, int a, int b) {
  const auto pose = [&](int f) { return odometry.trajectory[position.at(f)].world_from_cam; };
  // Each edge's relative pose is taken from the trajectory (built from the edges), so that the
  // composition equals the trajectory exactly.
  const auto step = [&](int i, int j) { return pose(i).inverse() * pose(j); };
  std::vector<Eigen::Isometry3d> steps;  // from b back to a, reversed below
  std::vector<Information6> infos;
  SpanEdge out;
  int f = b;
  while (f > a) {
    const Edge& e = *ending.at(f);
    out.broken = out.broken || e.type == "broken";
    if (e.i >= a) {
      steps.push_back(step(e.i, e.j));
      infos.push_back(e.information);
    } else {
      // A step-over (i, j) across keyframe a: the span starts with T_a_j = T_i_a^-1 T_i_j. Perturbing
      // T_i_a on the right by d moves T_a_i = T_i_a^-1 on the right by -Ad(T_i_a) d, so T_a_i's
      // covariance is Ad(T_i_a) Sigma_i_a Ad(T_i_a)^T; then the two compose as any chain.
      const Edge& before = *ending.at(a);
      const Eigen::Isometry3d T_i_a = step(e.i, a);
      const Eigen::Matrix<double, 6, 6> A = AdjointSE3(T_i_a);
      const Eigen::Matrix<double, 6, 6> sigma = A * Covariance(before.information) * A.transpose();
      const Information6 info_a_i = (0.5 * (sigma + sigma.transpose())).ldlt().solve(Information6::Identity());
      steps.push_back(ComposeChain({T_i_a.inverse(), step(e.i, e.j)}));
      infos.push_back(ComposeInformation({T_i_a.inverse(), step(e.i, e.j)}, {info_a_i, e.information}));
      out.broken = out.broken || before.type == "broken";
    }
    f = e.i;
  }
  std::reverse(steps.begin(), steps.end());
  std::reverse(infos.begin(), infos.end());
  out.T_a_b = step(a, b);
  out.information = ComposeInformation(steps, infos);
  return out;
}
}  // namespace

OptimisationStage::OptimisationStage(RunContext* ctx, const OptimisationInputs& in, const OptimiserOptions& options)
    : ctx_(ctx), session_(&in.session), registration_(&in.odometry), loops_(&in.loops), options_(options) {}

void OptimisationStage::BuildGraph() {
  odometry_ = registration_->trajectory;
  initial_ = PoseGraph();
  std::map<int, size_t> position;  // session frame -> index into odometry_ (registration's frame order)
  for (size_t k = 0; k < registration_->frames.size(); ++k) position[static_cast<int>(registration_->frames[k])] = k;
  const auto& kfs = loops_->keyframes;
  for (size_t f : kfs) {
    const size_t k = position.at(static_cast<int>(f));
    initial_.nodes.push_back({static_cast<int>(f), odometry_[k].t, odometry_[k].world_from_cam, false});
  }
  // Odometry between consecutive keyframes: the chain edges ending in (a, b].
  const auto& imu_steps = registration_->imu_steps;
  const bool imu_factors = options_.imu_factors && !imu_steps.empty();
  const std::vector<SpanEdge> spans = ComposeSpans(*registration_, kfs);
  for (size_t n = 1; n < kfs.size(); ++n) {
    const int a = static_cast<int>(kfs[n - 1]), b = static_cast<int>(kfs[n]);
    const SpanEdge& span = spans[n - 1];
    const bool broken = span.broken;
    PoseGraphEdge e;
    e.i = a;
    e.j = b;
    e.type = broken ? "broken" : "odometry";
    e.T_i_j = span.T_a_b;
    e.information = span.information;
    initial_.edges.push_back(e);
    // The IMU's own estimate of the span, from its per-step preintegrations (a broken span is already
    // bridged by the IMU, so it gets none).
    if (imu_factors && !broken) {
      std::vector<Eigen::Isometry3d> imu_chain;
      std::vector<Information6> imu_infos;
      for (size_t k = position.at(a) + 1; k <= position.at(b) && k - 1 < imu_steps.size(); ++k) {
        if (!imu_steps[k - 1].ok) break;
        imu_chain.push_back(imu_steps[k - 1].T_i_j);
        imu_infos.push_back(imu_steps[k - 1].information);
      }
      if (!imu_chain.empty() && imu_chain.size() == position.at(b) - position.at(a)) {
        PoseGraphEdge m;
        m.i = a;
        m.j = b;
        m.type = "imu";
        m.T_i_j = Eigen::Isometry3d::Identity();
        for (const Eigen::Isometry3d& T : imu_chain) m.T_i_j = m.T_i_j * T;
        // Rotation only (the marginal of the composed information): the IMU's translation rests on
        // velocities taken from the vision poses, so it is not a measurement independent of the
        // odometry edges; the gyro's rotation is.
        const Information6 full = ComposeInformation(imu_chain, imu_infos);
        m.information.setZero();
        m.information.bottomRightCorner<3, 3>() =
            full.bottomRightCorner<3, 3>() -
            full.bottomLeftCorner<3, 3>() * full.topLeftCorner<3, 3>().ldlt().solve(full.topRightCorner<3, 3>());
        initial_.edges.push_back(m);
      }
    }
  }
  AddGravityEdges();
  for (const LoopRecord& loop : loops_->loops) {
    PoseGraphEdge e;
    e.i = loop.edge.i;
    e.j = loop.edge.j;
    e.type = "loop";
    e.T_i_j = loop.edge.T_i_j;
    e.information = loop.edge.information;
    initial_.edges.push_back(e);
  }
}

void OptimisationStage::AddGravityEdges() {
  gravity_ = {{"enabled", false}, {"edges", 0}, {"skipped", 0}};
  const SessionInfo& session = *session_;
  const bool accel_only = !session.imu.empty() && !session.imu_has_gyro;
  const bool forced = options_.gravity_factors == "on";
  const bool on = forced || (options_.gravity_factors == "auto" && accel_only);
  if (!on || session.imu.empty() || initial_.nodes.size() < 2) {
    gravity_["reason"] = session.imu.empty() ? "no IMU" : !on ? "off for this session (gravity_factors)" : "one keyframe";
    return;
  }
  constexpr double kGravity = 9.81;
  // The vision stretch before the first broken step: its rotations are continuous, so they calibrate
  // the accelerometer and fix gravity in the world frame.
  size_t continuous = odometry_.size();
  for (size_t k = 0; k < registration_->chain.size(); ++k)
    if (registration_->chain[k].type == "broken") {
      continuous = k + 1;
      break;
    }
  continuous = std::min(continuous, odometry_.size());
  Eigen::Matrix3d cam_from_accel = session.cam_from_imu.linear();
  double time_offset = 0;
  double sigma_deg = options_.gravity_sigma_deg;
  std::optional<Eigen::Vector3d> gravity_world;  // unit, in the odometry's world frame
  if (options_.gravity_alignment == "vision") {
    std::vector<VisionPose> frames;
    for (size_t k = 0; k < continuous; ++k) frames.push_back({odometry_[k].t, odometry_[k].world_from_cam});
    AccelAlignmentOptions ao;
    ao.window = options_.gravity_window;
    ao.max_force_error = options_.gravity_max_force_error;
    ao.max_turn_deg = options_.gravity_sigma_deg;
    ao.max_time_offset = options_.gravity_max_time_offset;
    const AccelAlignment al = AlignAccelerometer(session.imu, session.imu_has_gyro, frames, cam_from_accel, ao);
    const Eigen::AngleAxisd aa(al.cam_from_accel);
    gravity_["alignment"] = {{"ok", al.ok},
                             {"estimated", al.estimated},
                             {"f_statistic", al.f_statistic},
                             {"windows", al.windows},
                             {"quasi_static", al.quasi_static},
                             {"inliers", al.inliers},
                             {"time_offset_s", al.time_offset},
                             {"sigma_deg", al.sigma_deg},
                             {"rms_deg", al.rms_deg},
                             {"raw_sigma_deg", al.raw_sigma_deg},
                             {"declared_error_deg", al.prior_error_deg},
                             {"tilt_range_deg", al.tilt_range_deg},
                             {"cam_from_accel_axis_angle_deg",
                              {aa.axis().x() * aa.angle() * 180 / M_PI, aa.axis().y() * aa.angle() * 180 / M_PI,
                               aa.axis().z() * aa.angle() * 180 / M_PI}}};
    if (!al.ok) gravity_["alignment"]["reason"] = al.reason;
    if (al.ok) {
      cam_from_accel = al.cam_from_accel;
      time_offset = al.time_offset;
      sigma_deg = std::max(sigma_deg, al.raw_sigma_deg);
      gravity_world = al.gravity_world;
    } else if (!forced) {
      gravity_["reason"] = "accelerometer not aligned with vision: " + al.reason;
      return;
    }
  }
  gravity_["enabled"] = true;
  gravity_["sigma_deg"] = sigma_deg;
  // A keyframe's window counts when its mean force is close to |g| and vision saw gravity move in the
  // camera by less than gravity_sigma_deg within it (the alignment's quasi-static rule; with the
  // declared alignment there is no vision gravity to test, and every window counts as before).
  std::map<int, size_t> position;  // session frame -> index into odometry_
  for (size_t k = 0; k < registration_->frames.size(); ++k) position[static_cast<int>(registration_->frames[k])] = k;
  const auto quasi_static = [&](int frame) {
    const size_t k = position.at(frame);
    if (!gravity_world || k == 0 || k + 1 >= odometry_.size()) return true;
    return GravityTiltRateDegPerS(odometry_[k - 1].world_from_cam.linear(), odometry_[k - 1].t,
                                  odometry_[k + 1].world_from_cam.linear(), odometry_[k + 1].t, *gravity_world) *
               options_.gravity_window <=
           options_.gravity_sigma_deg;
  };
  const auto direction = [&](const PoseGraphNode& node) -> std::optional<Eigen::Vector3d> {
    Eigen::Vector3d g;
    double magnitude = 0;
    if (!AccelWindowDirection(session.imu, session.imu_has_gyro, node.t + time_offset, options_.gravity_window,
                              cam_from_accel, &g, &magnitude))
      return std::nullopt;
    if (std::abs(magnitude - kGravity) > options_.gravity_max_force_error) return std::nullopt;
    if (!quasi_static(node.id)) return std::nullopt;
    return g;
  };
  std::vector<std::optional<Eigen::Vector3d>> seen(initial_.nodes.size());
  for (size_t n = 0; n < initial_.nodes.size(); ++n) seen[n] = direction(initial_.nodes[n]);
  if (!gravity_world) {
    // Declared alignment: gravity in the world frame as the mean of R_w_k g_k over the keyframes of the
    // continuous stretch (one window is a few degrees off: the camera's own acceleration).
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    int used = 0;
    const double end_t = odometry_[continuous - 1].t;
    for (size_t n = 0; n < initial_.nodes.size() && initial_.nodes[n].t <= end_t; ++n)
      if (seen[n]) sum += initial_.nodes[n].world_from_cam.linear() * *seen[n], ++used;
    gravity_["world_from"] = used;
    if (used == 0) {
      gravity_["enabled"] = false;
      gravity_["reason"] = "no keyframe window with a plausible gravity before the first broken step";
      return;
    }
    gravity_world = sum.normalized();
  }
  // The edges run from the first node, whose frame is the world's.
  const PoseGraphNode& a = initial_.nodes[0];
  const Eigen::Vector3d g0 = a.world_from_cam.linear().transpose() * *gravity_world;
  int edges = 0, skipped = 0;
  const double sigma = sigma_deg * M_PI / 180;
  for (size_t n = 1; n < initial_.nodes.size(); ++n) {
    const PoseGraphNode& b = initial_.nodes[n];
    if (!seen[n]) {
      ++skipped;
      continue;
    }
    initial_.edges.push_back(BuildGravityEdge(a.id, b.id, a.world_from_cam.inverse() * b.world_from_cam, g0, *seen[n], sigma));
    ++edges;
  }
  gravity_["edges"] = edges;
  gravity_["skipped"] = skipped;
}

OptimisationResult OptimisationStage::Run() {
  const auto start = std::chrono::steady_clock::now();
  BuildGraph();
  KeyBuilder kb(kName, kVersion);
  kb.Options(CanonicalOf(options_)).Value("graph", WriteG2o(initial_));
  const StageKey key = MakeKey(kb);
  SequentialStats stats(ctx_, kName, kVersion);
  stats.Add(key.digest, "pose graph");
  struct Result {
    PoseGraph graph;
    nlohmann::json summary;
  };
  const Result r = GetOrCompute<Result>(
      ctx_, kName, kVersion, key,
      [&]() {
        Result out{initial_, {}};
        const OptimiserSummary s = OptimisePoseGraph(options_, &out.graph);
        // Only what does not vary between runs goes into the cache (no timings, no solver report).
        out.summary = {{"ok", s.ok},
                       {"message", s.message},
                       {"initial_cost", s.initial_cost},
                       {"final_cost", s.final_cost},
                       {"iterations", s.iterations},
                       {"solves", s.solves},
                       {"pruned_edges", s.pruned_edges},
                       {"edge_weights", s.edge_weights},
                       {"edge_chi2", s.edge_chi2}};
        return out;
      },
      [](const Result& res, EntryWriter* w) {
        w->AddFile("pose_graph.json", PoseGraphToJson(res.graph).dump());
        w->SetMeta(res.summary);
      },
      [](const CacheEntry& e) {
        return Result{PoseGraphFromJson(nlohmann::json::parse(e.File("pose_graph.json")), "cache"), e.meta()};
      },
      &stats);
  optimised_ = r.graph;
  summary_ = r.summary;
  stats.Finish(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
  StageStats& s = ctx_->Stats(kName);
  std::lock_guard<std::mutex> lock(ctx_->stats_mutex());
  size_t loops = 0, imu_edges = 0;
  for (const PoseGraphEdge& e : initial_.edges) {
    loops += e.type == "loop";
    imu_edges += e.type == "imu";
  }
  s.summary = {{"nodes", initial_.nodes.size()},
               {"edges", initial_.edges.size()},
               {"loop_edges", loops},
               {"imu_edges", imu_edges},
               {"gravity", gravity_},
               {"initial_cost", summary_.value("initial_cost", 0.0)},
               {"final_cost", summary_.value("final_cost", 0.0)},
               {"iterations", summary_.value("iterations", 0)},
               {"pruned_edges", summary_.value("pruned_edges", nlohmann::json::array())},
               {"message", summary_.value("message", "")}};
  return {initial_, optimised_, summary_, Trajectory()};
}

std::vector<StampedPose> OptimisationStage::Trajectory() const {
  if (optimised_.nodes.empty()) return odometry_;
  std::map<int, size_t> position;  // session frame -> index into odometry_
  for (size_t k = 0; k < registration_->frames.size(); ++k) position[static_cast<int>(registration_->frames[k])] = k;
  std::vector<KeyframeCorrection> keyframes;
  for (size_t n = 0; n < optimised_.nodes.size(); ++n)
    keyframes.push_back({position.at(optimised_.nodes[n].id), initial_.nodes[n].world_from_cam,
                         optimised_.nodes[n].world_from_cam});
  return AnchorToKeyframes(odometry_, keyframes);
}

}  // namespace recon
