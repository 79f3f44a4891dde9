#include "tests/e2e/injected_loops.h"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <optional>
#include <random>
#include <set>
#include <tuple>

#include "pipeline/core/fs.h"
#include "pipeline/core/rigid.h"
#include "pipeline/eval/interpolate.h"

namespace recon::test {
namespace {

// Another sequence decoded, filtered and featured by the real stages into the run's cache, in a
// RunContext of its own (its items do not count in the run's statistics). The stages read their items
// back from the cache while loop_closure verifies, so the bundle lives in StageResults::extra.
struct ForeignSequence {
  SessionInfo session;
  std::unique_ptr<RunContext> ctx;
  std::unique_ptr<DecodeStage> decode;
  std::unique_ptr<DepthFilterStage> depth;
  std::unique_ptr<FeaturesStage> features;
  std::unique_ptr<CloudStage> clouds;
};

std::unique_ptr<ForeignSequence> LoadForeign(const std::filesystem::path& dir, StageStep& s) {
  auto f = std::make_unique<ForeignSequence>();
  f->session = ReadSession(dir, s.config.decode);
  f->ctx = std::make_unique<RunContext>(&s.ctx.cache(), &s.ctx.log(), s.ctx.threads(), std::set<std::string>{});
  f->decode = std::make_unique<DecodeStage>(f->ctx.get(), f->session, s.config.decode);
  f->decode->Run();
  f->depth = std::make_unique<DepthFilterStage>(f->ctx.get(), *f->decode, s.config.depth_filter);
  f->depth->Run();
  f->features = std::make_unique<FeaturesStage>(f->ctx.get(), FrameInputs{*f->decode, *f->depth}, s.config.features);
  f->features->Run();
  const CloudStageConfig cloud{s.config.cloud, RegistrationStage::Uses3d(s.config.registration)};
  f->clouds = std::make_unique<CloudStage>(f->ctx.get(), FrameInputs{*f->decode, *f->depth}, cloud);
  f->clouds->Run();
  return f;
}

struct Offset {
  double m = 0, deg = 0;
};
Offset OffsetOf(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  const Eigen::Isometry3d d = a.inverse() * b;
  return {TranslationM(d), RotationDeg(d)};
}

void InjectLoops(const InjectionSpec& spec, StageStep& s) {
  StageResults& r = s.results;
  const std::vector<size_t>& kf = r.vocabulary->keyframes.frames;
  std::mt19937 rng(spec.seed);
  const auto uniform = [&](size_t lo, size_t hi) { return std::uniform_int_distribution<size_t>(lo, hi)(rng); };
  // Node pairs as the detector would form them: the later keyframe at least min_time_gap after the
  // earlier one.
  const auto time = [&](size_t k) { return r.session.frames[kf[k]].t; };
  std::vector<std::pair<size_t, size_t>> node_pairs;
  for (size_t i = 0; i < kf.size(); ++i)
    for (size_t j = i + 1; j < kf.size(); ++j)
      if (time(j) - time(i) >= s.config.loop_closure.min_time_gap) node_pairs.push_back({i, j});
  ASSERT_FALSE(node_pairs.empty()) << "no keyframes min_time_gap apart";

  // (a) Foreign: every frame of the other sequences that has features and a cloud, in turn, for a
  // random node pair.
  auto foreign = std::make_shared<std::vector<std::unique_ptr<ForeignSequence>>>();
  std::vector<CandidateView> views;
  for (const auto& dir : spec.foreign_sessions) {
    foreign->push_back(LoadForeign(dir, s));
    const ForeignSequence& f = *foreign->back();
    for (size_t frame : f.features->frames())
      if (f.clouds->Has(frame))
        views.push_back({f.features.get(), f.clouds.get(), frame, fmt::format("{} frame {}", f.session.name, frame)});
  }
  r.extra["inject_loops"] = foreign;
  ASSERT_TRUE(spec.foreign == 0 || !views.empty()) << "no foreign frames";
  for (int n = 0; n < spec.foreign; ++n) {
    const auto [i, j] = node_pairs[uniform(0, node_pairs.size() - 1)];
    r.extra_loop_candidates.push_back({kf[i], kf[j], views[static_cast<size_t>(n) % views.size()], kSourceForeign});
  }

  // (b) Aliased: node pair (i, j) verified with the images of (i, m), m a keyframe that does see
  // what i sees (ground truth within 0.5 m and 30 degrees) and whose true pose is at least the spec's
  // offset away from j's. A third take the later j nearest to m beyond that offset at any time gap
  // (near i in time: the odometry's covariance is small), a third the nearest j at least
  // min_time_gap after i (as the detector pairs keyframes: over a long path, only the other loops can
  // tell), a third a random j at least min_time_gap after i.
  std::vector<std::optional<Eigen::Isometry3d>> gt(kf.size());
  for (size_t k = 0; k < kf.size(); ++k) gt[k] = InterpolatePose(r.session.groundtruth, time(k), 0.1);
  struct Choice {
    size_t i, m;
    std::vector<std::pair<double, size_t>> nodes;   // (how far beyond the offset, j), nearest first
    std::vector<std::pair<double, size_t>> gapped;  // those at least min_time_gap after i
  };
  std::vector<Choice> choices;
  for (size_t i = 0; i < kf.size(); ++i)
    for (size_t m = 0; m < kf.size(); ++m) {
      if (m == i || !gt[i] || !gt[m]) continue;
      const Offset o = OffsetOf(*gt[i], *gt[m]);
      if (o.m >= 0.5 || o.deg >= 30) continue;
      Choice c{i, m, {}, {}};
      for (size_t j = i + 1; j < kf.size(); ++j) {
        if (j == m || !gt[j]) continue;
        const Offset w = OffsetOf(*gt[m], *gt[j]);
        if (w.m < spec.min_offset_m && w.deg < spec.min_offset_deg) continue;
        c.nodes.push_back({std::max(w.m / spec.min_offset_m, w.deg / spec.min_offset_deg), j});
        if (time(j) - time(i) >= s.config.loop_closure.min_time_gap) c.gapped.push_back(c.nodes.back());
      }
      if (c.nodes.empty() || c.gapped.empty()) continue;
      std::sort(c.nodes.begin(), c.nodes.end());
      std::sort(c.gapped.begin(), c.gapped.end());
      choices.push_back(std::move(c));
    }
  ASSERT_FALSE(choices.empty()) << "no overlapping keyframes to alias (ground truth?)";
  std::shuffle(choices.begin(), choices.end(), rng);
  std::set<std::tuple<size_t, size_t, size_t>> used;
  int added = 0;
  for (size_t p = 0; added < spec.aliased && p < 20 * choices.size(); ++p) {
    const Choice& c = choices[p % choices.size()];
    const size_t j = added % 3 == 0   ? c.nodes.front().second
                     : added % 3 == 1 ? c.gapped.front().second
                                      : c.gapped[uniform(0, c.gapped.size() - 1)].second;
    if (!used.insert({c.i, j, c.m}).second) continue;
    const CandidateView view{r.features.get(), r.features_3d.get(), kf[c.m], fmt::format("own frame {}", kf[c.m])};
    r.extra_loop_candidates.push_back({kf[c.i], kf[j], view, kSourceAliased});
    ++added;
  }
  ASSERT_EQ(added, spec.aliased) << "could not choose the aliased candidates";
}

double Ate(const RunResult& r) { return r.manifest.at("metrics").at("ate_m").at("rmse").get<double>(); }

}  // namespace

StageTable WithInjectedLoops(const InjectionSpec& spec) {
  StageTable table = DefaultStages();
  const auto at = std::find_if(table.begin(), table.end(),
                               [](const PipelineStage& p) { return p.decl.name == LoopClosureStage::kName; });
  PipelineStage inject{StageDecl{"inject_loops",
                                 1,
                                 Granularity::kSession,
                                 {"vocabulary"},
                                 {},
                                 "wrong loop candidates with real appearance (test)"},
                       [spec](StageStep& s) { InjectLoops(spec, s); }};
  table.insert(at, inject);
  return table;
}

RunResult RunSession(const std::filesystem::path& session, const std::filesystem::path& work, const std::string& name,
                     const StageTable& table, const std::vector<std::string>& sets) {
  PipelineConfig config;
  std::vector<std::string> all = {"run.threads=2"};
  all.insert(all.end(), sets.begin(), sets.end());
  const ConfigLoader loader = LoadConfig(&config, "", all);
  RunRequest req;
  req.session = session;
  req.work_dir = work;
  req.name = name;
  req.until = "optimisation";
  Logger log(LogLevel::kWarn);
  return RunPipeline(req, config, loader, &log, table);
}

std::string InjectionOutcome::Describe() const {
  std::string out = fmt::format("{} injected, {} accepted", injected, accepted);
  for (const auto& [source, kinds] : rejected_by) {
    out += fmt::format("; {} rejected by", source);
    for (const auto& [kind, count] : kinds) out += fmt::format(" {} {}", kind, count);
  }
  return out;
}

InjectionOutcome OutcomeOf(const nlohmann::json& loops_json) {
  InjectionOutcome o;
  for (const nlohmann::json& c : loops_json.at("candidates")) {
    const std::string sources = c.at("sources").get<std::string>();
    std::string source;
    for (const char* s : {kSourceForeign, kSourceAliased})
      if (sources.find(s) != std::string::npos) source = s;
    if (source.empty()) continue;
    ++o.injected;
    if (c.at("accepted").get<bool>()) {
      ++o.accepted;
      o.accepted_lines.push_back(c.dump());
    } else {
      ++o.rejected_by[source][c.at("rejected_by").get<std::string>()];
    }
  }
  return o;
}

std::vector<std::string> DetectedLoops(const nlohmann::json& loops_json) {
  std::vector<std::string> out;
  for (const nlohmann::json& c : loops_json.at("candidates")) {
    const std::string sources = c.at("sources").get<std::string>();
    if (sources.find("injected") != std::string::npos || !c.at("accepted").get<bool>()) continue;
    out.push_back(fmt::format("({},{})", c.at("i").get<int>(), c.at("j").get<int>()));
  }
  return out;
}

void CheckInjectedLoopsAreRejected(const std::filesystem::path& session, const InjectionSpec& spec) {
  TempDir work("injected-loops");
  const RunResult plain = RunSession(session, work.path(), "plain", DefaultStages());
  const RunResult injected = RunSession(session, work.path(), "injected", WithInjectedLoops(spec));
  // The same candidates (all cached now) under the verification's own gates and the drift bound only.
  const RunResult relaxed =
      RunSession(session, work.path(), "relaxed", WithInjectedLoops(spec),
                 {"loop_acceptance.strict_2d_min_inliers=3", "loop_acceptance.strict_2d_min_inlier_ratio=0",
                  "loop_acceptance.strict_3d_min_fitness=0", "loop_acceptance.strict_3d_max_rmse_ratio=100",
                  "loop_acceptance.consistency=false"});
  const InjectionOutcome relaxed_outcome =
      OutcomeOf(nlohmann::json::parse(ReadInputFile(relaxed.run_dir / "loops.json")));
  const nlohmann::json loops_plain = nlohmann::json::parse(ReadInputFile(plain.run_dir / "loops.json"));
  const nlohmann::json loops_injected = nlohmann::json::parse(ReadInputFile(injected.run_dir / "loops.json"));
  const InjectionOutcome outcome = OutcomeOf(loops_injected);
  const double ate_plain = Ate(plain), ate_injected = Ate(injected);
  const std::vector<std::string> detected_plain = DetectedLoops(loops_plain),
                                 detected_injected = DetectedLoops(loops_injected);
  std::printf(
      "%s: %s\n  detected loops accepted: %zu without, %zu with the injected ones (%s)\n"
      "  ATE %.5f m without, %.5f m with\n  relaxed to the verification gates and the drift bound: %s\n",
      session.filename().string().c_str(), outcome.Describe().c_str(), detected_plain.size(), detected_injected.size(),
      detected_plain == detected_injected ? "same set" : "different sets", ate_plain, ate_injected,
      relaxed_outcome.Describe().c_str());
  ::testing::Test::RecordProperty("injected_accepted_relaxed", relaxed_outcome.accepted);
  ::testing::Test::RecordProperty("injected", outcome.injected);
  ::testing::Test::RecordProperty("injected_accepted", outcome.accepted);
  ::testing::Test::RecordProperty("ate_plain", fmt::format("{:.6f}", ate_plain));
  ::testing::Test::RecordProperty("ate_injected", fmt::format("{:.6f}", ate_injected));
  EXPECT_EQ(outcome.injected, spec.foreign + spec.aliased);
  EXPECT_EQ(outcome.accepted, 0) << "wrong loops accepted:\n"
                                 << fmt::format("{}", fmt::join(outcome.accepted_lines, "\n"));
  EXPECT_LE(std::abs(ate_injected - ate_plain), 0.05 * ate_plain) << "the injected loops moved the trajectory";
  // Every injected candidate went through the verification and got a reason.
  int rejected = 0;
  for (const auto& [source, kinds] : outcome.rejected_by)
    for (const auto& [kind, count] : kinds) rejected += count;
  EXPECT_EQ(rejected + outcome.accepted, outcome.injected);
}

}  // namespace recon::test
