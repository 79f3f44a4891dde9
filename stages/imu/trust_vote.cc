// Trust voting between independent estimates and information-weighted fusion on the tangent space
// (rules in the header).
#include "stages/imu/trust_vote.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>

namespace recon {

void VoteOptions::Describe(OptionVisitor& v) {
  v.Field("agree_translation", &agree_translation, Range(1e-6, 100).Doc("m, translation difference of agreement"));
  v.Field("agree_rotation_deg", &agree_rotation_deg, Range(1e-6, 180).Doc("deg, rotation difference of agreement"));
  v.Field("mahalanobis_gate", &mahalanobis_gate,
          AtLeast(0).Doc("chi^2 gate (6 dof) on the difference instead of the thresholds; 0 = thresholds"));
  v.Field("imu_gap_seconds", &imu_gap_seconds, AtLeast(0).Doc("s, longest vision gap the IMU alone bridges"));
  v.Field("min_fitness_3d", &min_fitness_3d, Range(0, 1).Doc("3D quality (fitness) a 3D fallback needs"));
  v.Field("min_quality_2d", &min_quality_2d, Range(0, 1).Doc("2D quality (inlier ratio) a 2D fallback needs"));
}

void VoteOptions::Check() const {
  CheckSpecs(*this);
}

namespace {

using Vector6d = Eigen::Matrix<double, 6, 1>;
constexpr double kRadToDeg = 180 / 3.14159265358979323846;

// xi with T_b ~ T_a Exp(xi), first order: (R_a^T (t_b - t_a), Log(R_a^T R_b)).
Vector6d Difference(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  const Eigen::AngleAxisd aa(Eigen::Matrix3d(a.linear().transpose() * b.linear()));
  Vector6d xi;
  xi << a.linear().transpose() * (b.translation() - a.translation()), aa.angle() * aa.axis();
  return xi;
}

Eigen::Isometry3d Plus(const Eigen::Isometry3d& a, const Vector6d& xi) {
  Eigen::Isometry3d out = a;
  const double angle = xi.tail<3>().norm();
  const Eigen::Matrix3d dR = angle < 1e-15 ? Eigen::Matrix3d::Identity()
                                           : Eigen::AngleAxisd(angle, xi.tail<3>() / angle).toRotationMatrix();
  out.linear() = a.linear() * dR;
  out.translation() = a.translation() + a.linear() * xi.head<3>();
  return out;
}

// Disagreement in units of the agreement bound: <= 1 agrees.
double Discrepancy(const Estimate& a, const Estimate& b, const VoteOptions& o) {
  const Vector6d xi = Difference(a.T_i_j, b.T_i_j);
  if (o.mahalanobis_gate > 0) {
    // Covariances from the informations; a zero information is taken as unknown (a huge covariance).
    const auto covariance = [](const Information6& info) -> Information6 {
      Eigen::SelfAdjointEigenSolver<Information6> es(0.5 * (info + info.transpose()));
      const Vector6d inv = es.eigenvalues().cwiseMax(1e-12).cwiseInverse();
      return es.eigenvectors() * inv.asDiagonal() * es.eigenvectors().transpose();
    };
    const Information6 S = covariance(a.information) + covariance(b.information);
    return std::sqrt(xi.dot(S.ldlt().solve(xi)) / o.mahalanobis_gate);
  }
  return std::max(xi.head<3>().norm() / o.agree_translation, xi.tail<3>().norm() * kRadToDeg / o.agree_rotation_deg);
}

std::string Figures(const Estimate& a, const Estimate& b) {
  const Vector6d xi = Difference(a.T_i_j, b.T_i_j);
  return fmt::format("{}-{} {:.3f} m {:.2f} deg", a.source, b.source, xi.head<3>().norm(),
                     xi.tail<3>().norm() * kRadToDeg);
}

VoteResult FromFused(const std::vector<Estimate>& estimates, std::string rule, std::string reason) {
  const Estimate fused = Fuse(estimates);
  VoteResult r;
  r.ok = true;
  r.T_i_j = fused.T_i_j;
  r.information = fused.information;
  r.rule = std::move(rule);
  r.reason = std::move(reason);
  for (const Estimate& e : estimates) r.used.push_back(e.source);
  return r;
}

VoteResult FromOne(const Estimate& e, std::string rule, std::string reason) {
  return FromFused({e}, std::move(rule), std::move(reason));
}

// The vision fallback among `vision`: the passing estimate of highest quality (3D first on ties).
VoteResult VisionFallback(const std::vector<const Estimate*>& vision, const VoteOptions& o, const std::string& why) {
  const Estimate* best = nullptr;
  for (const Estimate* e : vision) {
    const double min = e->source == "3d" ? o.min_fitness_3d : o.min_quality_2d;
    if (e->quality < min) continue;
    if (!best || e->quality > best->quality || (e->quality == best->quality && e->source == "3d")) best = e;
  }
  if (!best) {
    VoteResult r;
    r.rule = "broken";
    r.reason = why + "; no vision estimate of sufficient quality";
    return r;
  }
  return FromOne(*best, best->source + "_fallback",
                 why + fmt::format("; {} quality {:.2f}", best->source, best->quality));
}

}  // namespace

bool Agree(const Estimate& a, const Estimate& b, const VoteOptions& options) {
  return Discrepancy(a, b, options) <= 1;
}

Estimate Fuse(const std::vector<Estimate>& estimates) {
  if (estimates.empty()) return Estimate();
  Estimate out = estimates.front();
  Information6 total = Information6::Zero();
  for (const Estimate& e : estimates) total += e.information + 1e-9 * Information6::Identity();
  for (int iteration = 0; iteration < 5; ++iteration) {
    Vector6d weighted = Vector6d::Zero();
    for (const Estimate& e : estimates)
      weighted += (e.information + 1e-9 * Information6::Identity()) * Difference(out.T_i_j, e.T_i_j);
    const Vector6d step = total.ldlt().solve(weighted);
    out.T_i_j = Plus(out.T_i_j, step);
    if (step.norm() < 1e-12) break;
  }
  out.information = total - static_cast<double>(estimates.size()) * 1e-9 * Information6::Identity();
  out.source = estimates.size() == 1 ? estimates.front().source : "combined";
  return out;
}

VoteResult Vote(const std::optional<Estimate>& e2d, const std::optional<Estimate>& e3d,
                const std::optional<Estimate>& imu, double gap_seconds, const VoteOptions& o) {
  o.Check();
  std::vector<Estimate> present;  // in the order 2d, 3d, imu, each named by its slot
  const std::array<std::pair<const std::optional<Estimate>*, const char*>, 3> slots{
      {{&e2d, "2d"}, {&e3d, "3d"}, {&imu, "imu"}}};
  for (const auto& [e, name] : slots) {
    if (!e->has_value()) continue;
    present.push_back(**e);
    present.back().source = name;
  }
  const auto find = [&](const char* name) -> const Estimate* {
    for (const Estimate& e : present)
      if (e.source == name) return &e;
    return nullptr;
  };
  const bool short_gap = gap_seconds <= o.imu_gap_seconds;

  if (present.empty()) {
    VoteResult r;
    r.rule = "broken";
    r.reason = "no estimate";
    return r;
  }
  if (present.size() == 1) return FromOne(present[0], "single", "only " + present[0].source);

  if (present.size() == 2) {
    const Estimate &a = present[0], &b = present[1];
    if (Agree(a, b, o)) return FromFused(present, "all_agree", Figures(a, b));
    const std::string why = "disagree: " + Figures(a, b);
    if (const Estimate* m = find("imu"); m && short_gap)
      return FromOne(*m, "imu_short_gap", why + fmt::format("; vision gap {:.2f} s", gap_seconds));
    std::vector<const Estimate*> vision;
    for (const Estimate& e : present)
      if (e.source != "imu") vision.push_back(&e);
    return VisionFallback(vision, o, why);
  }

  // Three present: 0 = 2d, 1 = 3d, 2 = imu.
  double d[3][3] = {};
  int agreeing = 0;
  for (int i = 0; i < 3; ++i)
    for (int j = i + 1; j < 3; ++j) {
      d[i][j] = d[j][i] = Discrepancy(present[i], present[j], o);
      agreeing += d[i][j] <= 1;
    }
  const std::string figures = Figures(present[0], present[1]) + ", " + Figures(present[0], present[2]) + ", " +
                              Figures(present[1], present[2]);
  if (agreeing == 3) return FromFused(present, "all_agree", figures);
  if (agreeing >= 1) {
    int drop = -1;
    if (agreeing == 1) {  // the pair that agrees stays
      for (int k = 0; k < 3; ++k)
        if (d[(k + 1) % 3][(k + 2) % 3] <= 1) drop = k;
    } else {  // a~c, b~c, a!~b: c is the centre; drop whichever of a, b is farther from it
      for (int c = 0; c < 3; ++c) {
        const int a = (c + 1) % 3, b = (c + 2) % 3;
        if (d[a][c] <= 1 && d[b][c] <= 1) drop = d[a][c] >= d[b][c] ? a : b;
      }
    }
    std::vector<Estimate> kept;
    for (int k = 0; k < 3; ++k)
      if (k != drop) kept.push_back(present[static_cast<size_t>(k)]);
    return FromFused(kept, "drop_" + present[static_cast<size_t>(drop)].source, figures);
  }
  const std::string why = "all disagree: " + figures;
  if (short_gap) return FromOne(present[2], "imu_short_gap", why + fmt::format("; vision gap {:.2f} s", gap_seconds));
  if (present[1].quality >= o.min_fitness_3d)
    return FromOne(present[1], "3d_fallback",
                   why + fmt::format("; vision gap {:.2f} s, 3d quality {:.2f}", gap_seconds, present[1].quality));
  VoteResult r;
  r.rule = "broken";
  r.reason = why + fmt::format("; vision gap {:.2f} s, 3d quality {:.2f} < {:.2f}", gap_seconds, present[1].quality,
                               o.min_fitness_3d);
  return r;
}

}  // namespace recon
