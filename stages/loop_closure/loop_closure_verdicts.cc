// The loop_closure stage's verdicts on its verified candidates (LoopClosureStage::Decide): each
// candidate's own test (JudgeVerification), the odometry drift bound, each loop against the
// odometry's covariance, then pairwise consistency of the loops left (PCM). Every candidate gets a verdict with its
// rule or its reason (loops.json), and run.json's summary counts them.
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>

#include "stages/loop_closure/loop_closure_stage.h"
#include "stages/loop_closure/loop_consistency.h"

namespace recon {
namespace {

// The odometry's step informations, per trajectory index, as the optimiser composes them: chain
// edge c is the step into the trajectory frame c.j (optimisation_stage.cc, BuildGraph).
OdometryCovariance OdometryCovarianceOf(const Odometry& odometry) {
  std::map<int, size_t> position;
  for (size_t k = 0; k < odometry.frames.size(); ++k) position[static_cast<int>(odometry.frames[k])] = k;
  std::vector<Eigen::Isometry3d> poses;
  poses.reserve(odometry.trajectory.size());
  for (const StampedPose& p : odometry.trajectory) poses.push_back(p.world_from_cam);
  std::vector<Information6> info(poses.size(), Information6::Zero());
  for (const Edge& c : odometry.chain) {
    const auto it = position.find(c.j);
    if (it != position.end() && it->second > 0) info[it->second] = c.information;
  }
  return OdometryCovariance(std::move(poses), info);
}

std::string PairText(const Edge& e) { return fmt::format("({},{})", e.i, e.j); }

}  // namespace

double LoopClosureStage::ExpectedRmse(const Candidate& c) const {
  const size_t fi = keyframes_->frames[c.match];
  const CandidateView view = LaterView(c);
  if (!clouds_->Has(fi) || !view.clouds->Has(view.frame)) return std::numeric_limits<double>::infinity();
  return ExpectedIcpRmse(clouds_->Get(fi), view.clouds->Get(view.frame), icp_);
}

LoopClosureResult LoopClosureStage::Decide(const std::vector<Candidate>& candidates,
                                           const std::vector<Edge>& edges) const {
  const size_t n = candidates.size();
  std::vector<LoopVerdict> verdicts(n);
  std::vector<std::string> drift_notes(n);
  for (size_t k = 0; k < n; ++k) {
    verdicts[k] = JudgeVerification(edges[k], acceptance_, [&] { return ExpectedRmse(candidates[k]); });
    if (!verdicts[k].accepted) continue;
    // Each loop alone against the odometry: it cannot have drifted further than this.
    if (!WithinDrift(candidates[k], edges[k], &drift_notes[k])) {
      verdicts[k] = LoopVerdict{false, "", kRejectDrift, "beyond the odometry drift bound: " + drift_notes[k]};
    }
  }

  // The loops left, against the odometry's covariance and against each other (PCM).
  const double bound = ChiSquare6Quantile(acceptance_.consistency_confidence);
  nlohmann::json consistency = {{"enabled", acceptance_.consistency}, {"chi2_bound", bound}};
  std::vector<std::string> consistency_notes(n);
  std::vector<double> against_odometry(n, -1);
  if (acceptance_.consistency) {
    const OdometryCovariance odometry = OdometryCovarianceOf(*registration_);
    const auto measurement = [&](size_t k) {
      const Candidate& c = candidates[k];
      return LoopMeasurement{keyframes_->position[c.match], keyframes_->position[c.query], edges[k].T_i_j,
                             edges[k].information};
    };
    // Each loop with the odometry between its keyframes: a cycle of its own. The drift bound above is
    // the generous, model-free envelope; this is the covariance the pose graph will believe.
    for (size_t k = 0; k < n; ++k) {
      if (!verdicts[k].accepted) continue;
      const CycleCheck check = CheckAgainstOdometry(measurement(k), odometry);
      against_odometry[k] = check.mahalanobis2;
      if (check.mahalanobis2 > bound)
        verdicts[k] = LoopVerdict{
            false, "", kRejectOdometry,
            fmt::format("inconsistent with the odometry: Mahalanobis^2 {:.1f} > {:.1f} ({:.3f} m / {:.1f} deg)",
                        check.mahalanobis2, bound, check.error.head<3>().norm(),
                        check.error.tail<3>().norm() * 180 / M_PI)};
    }
    std::vector<size_t> loops;
    for (size_t k = 0; k < n; ++k)
      if (verdicts[k].accepted) loops.push_back(k);
    consistency["loops_checked"] = loops.size();
    std::vector<LoopMeasurement> m;
    m.reserve(loops.size());
    for (size_t k : loops) m.push_back(measurement(k));
    std::vector<std::vector<double>> d2(loops.size(), std::vector<double>(loops.size(), 0.0));
    std::vector<std::vector<char>> ok(loops.size(), std::vector<char>(loops.size(), 1));
    size_t inconsistent_pairs = 0;
    for (size_t p = 0; p < loops.size(); ++p)
      for (size_t q = p + 1; q < loops.size(); ++q) {
        d2[p][q] = d2[q][p] = CheckCycle(m[p], m[q], odometry).mahalanobis2;
        ok[p][q] = ok[q][p] = d2[p][q] <= bound;
        inconsistent_pairs += !ok[p][q];
      }
    const std::vector<size_t> kept = LargestConsistentSet(ok, d2);
    std::vector<char> in_set(loops.size(), 0);
    for (size_t p : kept) in_set[p] = 1;
    for (size_t p = 0; p < loops.size(); ++p) {
      if (in_set[p]) {
        consistency_notes[loops[p]] = fmt::format("consistent with the {} other loops kept", kept.size() - 1);
        continue;
      }
      // The kept loops this one contradicts, worst first (a maximal set: there is at least one).
      std::vector<size_t> against;
      for (size_t q : kept)
        if (!ok[p][q]) against.push_back(q);
      std::stable_sort(against.begin(), against.end(), [&](size_t x, size_t y) { return d2[p][x] > d2[p][y]; });
      std::string list;
      for (size_t r = 0; r < against.size() && r < 3; ++r)
        list += fmt::format("{}{} (Mahalanobis^2 {:.1f})", r ? ", " : "", PairText(edges[loops[against[r]]]),
                            d2[p][against[r]]);
      if (against.size() > 3) list += fmt::format(" and {} more", against.size() - 3);
      verdicts[loops[p]] =
          LoopVerdict{false, "", kRejectInconsistent,
                      fmt::format("inconsistent with loops {} of the {} mutually consistent ones kept (bound {:.1f})",
                                  list, kept.size(), bound)};
    }
    consistency["pairs_inconsistent"] = inconsistent_pairs;
    consistency["kept"] = kept.size();
  }

  LoopClosureResult result;
  std::map<std::string, size_t> accepted_by, rejected_by;
  std::vector<double> accepted_chi2;  // the accepted loops' Mahalanobis^2 against the odometry
  for (size_t k = 0; k < n; ++k) {
    const Candidate& c = candidates[k];
    const Edge& e = edges[k];
    const LoopVerdict& v = verdicts[k];
    nlohmann::json j = {{"i", e.i},
                        {"j", e.j},
                        {"sources", c.sources},
                        {"bow_score", c.bow_score},
                        {"inliers", e.inliers},
                        {"accepted", v.accepted},
                        {"verdict", v.accepted ? "accepted" : "rejected"}};
    if (v.accepted) {
      j["rule"] = v.rule;
      ++accepted_by[v.rule];
    } else {
      j["rejected_by"] = v.kind;
      j["reason"] = v.reason;
      ++rejected_by[v.kind];
    }
    if (e.combination != Combination::kNone) j["verification"] = e.combination_note;
    if (!drift_notes[k].empty()) j["odometry"] = drift_notes[k];
    if (!consistency_notes[k].empty()) j["consistency"] = consistency_notes[k];
    if (c.view) j["view"] = c.view->label;
    if (against_odometry[k] >= 0) j["odometry_mahalanobis2"] = against_odometry[k];
    if (v.accepted && against_odometry[k] >= 0) accepted_chi2.push_back(against_odometry[k]);
    result.candidates.push_back(std::move(j));
    if (v.accepted) result.loops.push_back({e, c.sources, c.bow_score});
  }
  StageStats& s = ctx_->Stats(kName);
  std::lock_guard<std::mutex> lock(ctx_->stats_mutex());
  s.summary = {{"keyframes", keyframes_->frames.size()},
               {"candidates", n},
               {"loops", result.loops.size()},
               {"accepted", accepted_by},
               {"rejected", rejected_by},
               {"consistency", consistency},
               {"vocabulary_words", (*vocabulary_)->size()}};
  // A calibration check of the registration's information (odometry and loop edges as registered):
  // if it is right, each accepted loop's cycle with the odometry is chi-square with 6 degrees of
  // freedom (median 5.35, p95 12.59), truncated at the consistency gate.
  if (!accepted_chi2.empty()) {
    std::sort(accepted_chi2.begin(), accepted_chi2.end());
    const size_t m = accepted_chi2.size();
    s.summary["odometry_chi2"] = {{"count", m},
                                  {"median", m % 2 ? accepted_chi2[m / 2] : 0.5 * (accepted_chi2[m / 2 - 1] + accepted_chi2[m / 2])},
                                  {"p95", accepted_chi2[std::min(m - 1, m * 95 / 100)]},
                                  {"chi2_6_median", 5.348},
                                  {"chi2_6_p95", 12.592}};
  }
  return result;
}

}  // namespace recon
