#include "stages/registration/register_3d.h"

#include <fmt/format.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include <algorithm>
#include <chrono>
#include <cmath>

namespace recon {
namespace {

double MsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

constexpr size_t kMinCloudPoints = 10;

}  // namespace

Register3DResult Register3D(const CloudFeatures& ci, const CloudFeatures& cj, const std::optional<PosePrediction>& init,
                            bool global_first, const GlobalOptions& global, const IcpOptions& icp, uint64_t seed) {
  Register3DResult r;
  Edge& e = r.edge;
  e.method = "3d";
  nlohmann::json& d = e.diagnostics;
  d["points_i"] = ci.size();
  d["points_j"] = cj.size();
  if (ci.size() < kMinCloudPoints || cj.size() < kMinCloudPoints) {
    e.reason = fmt::format("clouds too small ({} and {} points)", ci.size(), cj.size());
    return r;
  }
  auto accept = [&](const IcpResult& res) {
    e.ok = true;
    e.reason.clear();
    e.T_i_j = res.T_target_source;
    e.information = res.information;
    e.inliers = static_cast<int>(res.fitness * static_cast<double>(cj.size()) + 0.5);
    e.rmse = res.rmse;
    d["fitness"] = res.fitness;
    e.quality = res.fitness;
    d["icp_iterations"] = res.iterations;
  };
  std::string tried;
  if (init && !global_first) {
    const auto t0 = std::chrono::steady_clock::now();
    const IcpResult res = AlignIcp(ci, cj, init->T_i_j, icp);
    r.icp_ms += MsSince(t0);
    d["init"] = init->source;
    if (res.ok) {
      accept(res);
      return r;
    }
    tried = fmt::format("ICP from the {} estimate failed ({}); ", init->source, res.reason);
    d["icp_from_init"] = res.reason;
  }
  const auto t1 = std::chrono::steady_clock::now();
  const GlobalResult g = AlignGlobal(ci, cj, global, seed);
  r.global_ms = MsSince(t1);
  d["init"] = "global";
  d["global"] = {{"ok", g.ok}, {"reason", g.reason}, {"correspondences", g.correspondences}, {"inliers", g.inliers},
                 {"fitness", g.fitness}, {"iterations", g.iterations}};
  if (!g.ok) {
    e.reason = tried + "global registration failed: " + g.reason;
    return r;
  }
  const auto t2 = std::chrono::steady_clock::now();
  const IcpResult res = AlignIcp(ci, cj, g.T_target_source, icp);
  r.icp_ms += MsSince(t2);
  if (!res.ok) {
    e.reason = tried + "ICP after global registration failed: " + res.reason;
    return r;
  }
  accept(res);
  return r;
}

namespace {

// First-order Log of a^-1 b in edge.h's (rho, phi) order: enough for agreeing estimates.
Eigen::Matrix<double, 6, 1> Difference(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  const Eigen::Isometry3d d = a.inverse() * b;
  Eigen::Matrix<double, 6, 1> delta;
  const Eigen::AngleAxisd aa(d.linear());
  delta << d.translation(), aa.angle() * aa.axis();
  return delta;
}

// The covariance of an information matrix; directions it does not see get a huge variance.
Information6 CovarianceOf(const Information6& info) {
  Eigen::SelfAdjointEigenSolver<Information6> eig(0.5 * (info + info.transpose()));
  Eigen::Matrix<double, 6, 1> inv = eig.eigenvalues();
  const double floor = std::max(1e-12, 1e-12 * inv.maxCoeff());
  for (int k = 0; k < 6; ++k) inv(k) = 1.0 / std::max(inv(k), floor);
  return eig.eigenvectors() * inv.asDiagonal() * eig.eigenvectors().transpose();
}

}  // namespace

std::optional<AgreeingPair> AgreeingPairOf(const Edge& combined) {
  if (combined.method != "combined" || combined.combination != Combination::kAgree || !combined.estimate_2d ||
      !combined.estimate_3d)
    return std::nullopt;
  return AgreeingPair{combined.estimate_2d->T_i_j, combined.estimate_3d->T_i_j, combined.estimate_2d->information,
                      combined.estimate_3d->information};
}

Calibration2d Calibrate2dVariance(const std::vector<AgreeingPair>& pairs, double factor_3d, size_t min_pairs) {
  Calibration2d out;
  out.pairs = pairs.size();
  const size_t needed = std::max<size_t>(min_pairs, 7);  // the bias test needs a sample covariance
  if (pairs.size() < needed) {
    out.reason = fmt::format("{} agreeing pairs, fewer than the {} needed", pairs.size(), needed);
    out.too_few = true;
    return out;
  }
  struct Prepared {
    Eigen::Matrix<double, 6, 1> d;
    Information6 c2, c3;
  };
  std::vector<Prepared> prepared;
  prepared.reserve(pairs.size());
  Eigen::Matrix<double, 6, 1> mean = Eigen::Matrix<double, 6, 1>::Zero();
  for (const AgreeingPair& p : pairs) {
    prepared.push_back({Difference(p.T2d, p.T3d), CovarianceOf(p.info2d), factor_3d * CovarianceOf(p.info3d)});
    mean += prepared.back().d;
  }
  const double n = static_cast<double>(prepared.size());
  mean /= n;
  Information6 scatter = Information6::Zero();
  for (const Prepared& p : prepared) scatter += (p.d - mean) * (p.d - mean).transpose();
  scatter /= n - 1;
  out.bias_t2 = n * mean.dot(CovarianceOf(scatter) * mean);
  constexpr double kChi2Quantile999Of6 = 22.458;
  if (!(out.bias_t2 <= kChi2Quantile999Of6)) {
    out.reason = fmt::format("2d and 3d differ systematically (Hotelling T^2 {:.1f} > {:.1f}): one is biased",
                             out.bias_t2, kChi2Quantile999Of6);
    return out;
  }
  std::vector<double> m2(prepared.size());
  const auto median_at = [&](double s) {
    for (size_t k = 0; k < prepared.size(); ++k) {
      const Information6 sum = s * prepared[k].c2 + prepared[k].c3;
      m2[k] = prepared[k].d.dot(sum.ldlt().solve(prepared[k].d));
    }
    std::nth_element(m2.begin(), m2.begin() + static_cast<std::ptrdiff_t>(m2.size() / 2), m2.end());
    return m2[m2.size() / 2];
  };
  constexpr double kChi2Median6 = 5.348;  // median of chi-square with 6 degrees of freedom
  // The sample median's standard deviation, 1 / (2 pdf(median) sqrt(n)), pdf = 0.1234 for 6 dof:
  // only an excess of three of them counts (a 2D covariance that is a small part of the sum moves
  // the median little, so noise alone would ask for a large factor).
  const double margin = 3 * 4.052 / std::sqrt(n);
  const double at_one = median_at(1.0);
  if (!(at_one > kChi2Median6 + margin)) {
    out.reason = fmt::format("differences within the claimed covariances (median Mahalanobis^2 {:.2f} <= {:.2f})",
                             at_one, kChi2Median6 + margin);
    return out;
  }
  // The median falls as s grows; bisect log10(s) in [0, 8].
  double lo = 0, hi = 8;
  if (!(median_at(std::pow(10.0, hi)) > kChi2Median6)) {
    for (int it = 0; it < 40; ++it) {
      const double mid = 0.5 * (lo + hi);
      (median_at(std::pow(10.0, mid)) > kChi2Median6 ? lo : hi) = mid;
    }
  }
  out.factor = std::pow(10.0, hi);
  out.reason = fmt::format("median Mahalanobis^2 {:.2f} at factor 1", at_one);
  return out;
}

void RefuseCombined(double factor_2d, double factor_3d, Edge* edge) {
  const std::optional<AgreeingPair> p = AgreeingPairOf(*edge);
  if (!p) return;
  Edge a, b;
  a.T_i_j = p->T2d;
  a.information = p->info2d / factor_2d;
  b.T_i_j = p->T3d;
  b.information = p->info3d / factor_3d;
  const Edge fused = FuseEstimates(a, b);
  edge->T_i_j = fused.T_i_j;
  edge->information = fused.information;
  edge->diagnostics["variance_factors"] = {{"2d", factor_2d}, {"3d", factor_3d}};
}

void UseThreeDOfAgreement(Edge* edge) {
  const std::optional<AgreeingPair> p = AgreeingPairOf(*edge);
  if (!p) return;
  edge->T_i_j = p->T3d;
  edge->information = p->info3d;
  edge->diagnostics["fusion"] = "3d alone: too few agreeing pairs to check the 2d information";
}

Edge FuseEstimates(const Edge& a, const Edge& b) {
  const Eigen::Matrix<double, 6, 1> delta = Difference(a.T_i_j, b.T_i_j);
  const Information6 sum = a.information + b.information;
  const Eigen::Matrix<double, 6, 1> step = sum.ldlt().solve(b.information * delta);
  Edge out = b;
  out.T_i_j = a.T_i_j;
  const double angle = step.tail<3>().norm();
  Eigen::Isometry3d e = Eigen::Isometry3d::Identity();
  if (angle > 0) e.linear() = Eigen::AngleAxisd(angle, step.tail<3>() / angle).toRotationMatrix();
  e.translation() = step.head<3>();
  out.T_i_j = a.T_i_j * e;
  out.information = sum;
  return out;
}

Edge CombineEstimates(const Edge& e2d, const Edge& e3d, const CloudFeatures& ci, const CloudFeatures& cj,
                      const CombineOptions& options) {
  Edge out;
  std::string path;
  Combination how = Combination::kBothFailed;
  if (e2d.ok && e3d.ok) {
    const Eigen::Isometry3d diff = e2d.T_i_j.inverse() * e3d.T_i_j;
    const double dt = TranslationM(diff), dr = RotationDeg(diff);
    if (dt <= options.agree_translation && dr <= options.agree_rotation_deg) {
      out = options.fuse ? FuseEstimates(e2d, e3d) : e3d;
      out.method = "combined";
      how = Combination::kAgree;
      path = fmt::format("{} ({:.3f} m, {:.2f} deg): 3d refined from the 2d guess{}", kCombinationAgree, dt, dr,
                         options.fuse ? ", fused by information" : "");
    } else {
      // Judge both transforms on the same geometry: the better-aligned clouds win.
      const double max_distance = 2.0 * std::max(ci.voxel_size, cj.voxel_size);
      const AlignmentQuality q2 = EvaluateAlignment(ci, cj, e2d.T_i_j, max_distance);
      const AlignmentQuality q3 = EvaluateAlignment(ci, cj, e3d.T_i_j, max_distance);
      const bool pick3 = q3.fitness > q2.fitness || (q3.fitness == q2.fitness && q3.rmse <= q2.rmse);
      out = pick3 ? e3d : e2d;
      how = Combination::kDisagree;
      path = fmt::format("{} ({:.3f} m, {:.2f} deg): chose {} (cloud fitness 2d {:.3f}, 3d {:.3f}; "
                         "rmse 2d {:.4f}, 3d {:.4f})",
                         kCombinationDisagree, dt, dr, pick3 ? "3d" : "2d", q2.fitness, q3.fitness, q2.rmse, q3.rmse);
    }
  } else if (e2d.ok) {
    out = e2d;
    how = Combination::kOnly2d;
    path = "3d failed (" + e3d.reason + "): took 2d";
  } else if (e3d.ok) {
    out = e3d;
    how = Combination::kOnly3d;
    path = "2d failed (" + e2d.reason + "): took 3d";
  } else {
    out = e2d;
    out.method = "combined";
    out.reason = "2d: " + e2d.reason + "; 3d: " + e3d.reason;
    path = "both failed";
  }
  // The selected estimate's own figures are in its sub-estimate; the edge keeps both and the note.
  out.diagnostics = nlohmann::json::object();
  out.quality.reset();
  out.estimate_2d = EstimateOf(e2d);
  out.estimate_3d = EstimateOf(e3d);
  out.combination = how;
  out.combination_note = path;
  return out;
}

}  // namespace recon
