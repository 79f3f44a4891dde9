#include "stages/loop_closure/loop_consistency.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <stdexcept>

#include "pipeline/core/rigid.h"

namespace recon {
namespace {

// The covariance of an information matrix; a direction it does not see gets a huge but finite
// variance (as the optimiser's composition does).
Covariance6 CovarianceOfInformation(const Information6& info) {
  const Information6 regular = 0.5 * (info + info.transpose()) + 1e-9 * Information6::Identity();
  return regular.ldlt().solve(Information6::Identity());
}

// First-order Log of E in edge.h's (rho, phi) order.
Eigen::Matrix<double, 6, 1> LogOf(const Eigen::Isometry3d& E) {
  Eigen::Matrix<double, 6, 1> e;
  const Eigen::AngleAxisd aa(E.linear());
  e << E.translation(), aa.angle() * aa.axis();
  return e;
}

// e^T C^-1 e over C's eigenvectors, eigenvalues floored relative to the largest (a covariance with a
// huge variance in one direction stays invertible in the others).
double Mahalanobis2(const Eigen::Matrix<double, 6, 1>& e, const Covariance6& C) {
  const Eigen::SelfAdjointEigenSolver<Covariance6> eig(0.5 * (C + C.transpose()));
  const Eigen::Matrix<double, 6, 1> lambda = eig.eigenvalues();
  const double floor = std::max(1e-300, 1e-14 * lambda.maxCoeff());
  const Eigen::Matrix<double, 6, 1> proj = eig.eigenvectors().transpose() * e;
  double d2 = 0;
  for (int k = 0; k < 6; ++k) d2 += proj(k) * proj(k) / std::max(lambda(k), floor);
  return d2;
}

}  // namespace

OdometryCovariance::OdometryCovariance(std::vector<Eigen::Isometry3d> poses,
                                       const std::vector<Information6>& step_information)
    : poses_(std::move(poses)) {
  if (step_information.size() != poses_.size())
    throw std::invalid_argument("OdometryCovariance: one information per pose expected");
  while (leaves_ < poses_.size()) leaves_ *= 2;
  tree_.assign(2 * leaves_, Covariance6::Zero());
  for (size_t k = 1; k < poses_.size(); ++k) {
    const Covariance6 A = AdjointSE3(poses_[k]);
    tree_[leaves_ + k] = A * CovarianceOfInformation(step_information[k]) * A.transpose();
  }
  for (size_t n = leaves_; n-- > 1;) tree_[n] = tree_[2 * n] + tree_[2 * n + 1];
}

Covariance6 OdometryCovariance::WorldSum(size_t from, size_t to) const {
  Covariance6 sum = Covariance6::Zero();
  // Leaves [from + 1, to], bottom-up.
  size_t lo = from + 1 + leaves_, hi = to + 1 + leaves_;  // half-open [lo, hi)
  while (lo < hi) {
    if (lo & 1) sum += tree_[lo++];
    if (hi & 1) sum += tree_[--hi];
    lo /= 2;
    hi /= 2;
  }
  return sum;
}

Covariance6 OdometryCovariance::RelativeCovariance(size_t from, size_t to) const {
  // P_from^-1 Exp(w) P_to = P_from^-1 P_to Exp(Ad(P_to^-1) w) for the steps between them.
  const Covariance6 A = AdjointSE3(poses_[to].inverse());
  return A * WorldSum(from, to) * A.transpose();
}

CycleCheck CheckCycle(const LoopMeasurement& x, const LoopMeasurement& y, const OdometryCovariance& odometry) {
  // E = Z_ab P_b^-1 P_d Z_cd^-1 P_c^-1 P_a, loops x = (a, b) and y = (c, d).
  const size_t a = x.a, b = x.b, c = y.a, d = y.b;
  const Eigen::Isometry3d &Pa = odometry.pose(a), &Pb = odometry.pose(b), &Pc = odometry.pose(c),
                          &Pd = odometry.pose(d);
  const Eigen::Isometry3d tail_a = Pc.inverse() * Pa;            // P_c^-1 P_a
  const Eigen::Isometry3d tail_cd = y.T_a_b.inverse() * tail_a;  // Z_cd^-1 P_c^-1 P_a
  const Eigen::Isometry3d tail_d = Pd * tail_cd;                 // P_d Z_cd^-1 P_c^-1 P_a
  const Eigen::Isometry3d tail_b = Pb.inverse() * tail_d;        // P_b^-1 P_d Z_cd^-1 P_c^-1 P_a
  const Eigen::Isometry3d E = x.T_a_b * tail_b;
  CycleCheck out;
  out.error = LogOf(E);
  // Each factor's right (or, for the poses, world-frame left) perturbation moves E on the right by
  // the adjoint of the inverse of what stands to its right: X Exp(u) Y = X Y Exp(Ad(Y^-1) u).
  Covariance6 sigma = Covariance6::Zero();
  const Covariance6 J_ab = AdjointSE3(tail_b.inverse());
  sigma += J_ab * CovarianceOfInformation(x.information) * J_ab.transpose();
  // (Z_cd Exp(u))^-1 = Exp(-u) Z_cd^-1: inserted to the left of Z_cd^-1, sign irrelevant here.
  const Covariance6 J_cd = AdjointSE3(tail_cd.inverse());
  sigma += J_cd * CovarianceOfInformation(y.information) * J_cd.transpose();
  // Odometry step k moves the poses at positions >= k by Exp(w_k) on the left: through P_b^-1 P_d by
  // ([d >= k] - [b >= k]) Ad(tail_d^-1) w_k, through P_c^-1 P_a by ([a >= k] - [c >= k]) Ad(P_a^-1) w_k.
  // The coefficients are constant between consecutive node positions.
  const Covariance6 G1 = AdjointSE3(tail_d.inverse()), G2 = AdjointSE3(Pa.inverse());
  std::vector<size_t> cuts = {a, b, c, d};
  std::sort(cuts.begin(), cuts.end());
  for (size_t n = 0; n + 1 < cuts.size(); ++n) {
    const size_t lo = cuts[n], hi = cuts[n + 1];
    if (lo == hi) continue;
    const size_t k = hi;  // any step in (lo, hi]
    const double s1 = static_cast<double>(d >= k) - static_cast<double>(b >= k);
    const double s2 = static_cast<double>(a >= k) - static_cast<double>(c >= k);
    if (s1 == 0 && s2 == 0) continue;
    const Covariance6 J = s1 * G1 + s2 * G2;
    sigma += J * odometry.WorldSum(lo, hi) * J.transpose();
  }
  out.mahalanobis2 = Mahalanobis2(out.error, sigma);
  return out;
}

CycleCheck CheckAgainstOdometry(const LoopMeasurement& x, const OdometryCovariance& odometry) {
  const Eigen::Isometry3d odo = odometry.pose(x.a).inverse() * odometry.pose(x.b);
  const Eigen::Isometry3d E = x.T_a_b.inverse() * odo;
  CycleCheck out;
  out.error = LogOf(E);
  // (Z Exp(u))^-1 = Exp(-u) Z^-1 moves E by Ad(E^-1) u; the steps in (a, b] move P_b by Exp(w) on
  // the left, E by Ad(P_b^-1) w; earlier steps move both poses alike.
  const Covariance6 J_z = AdjointSE3(E.inverse()), J_o = AdjointSE3(odometry.pose(x.b).inverse());
  const Covariance6 sigma = J_z * CovarianceOfInformation(x.information) * J_z.transpose() +
                            J_o * odometry.WorldSum(x.a, x.b) * J_o.transpose();
  out.mahalanobis2 = Mahalanobis2(out.error, sigma);
  return out;
}

double ChiSquare6Quantile(double p) {
  if (!(p > 0 && p < 1)) throw std::invalid_argument("ChiSquare6Quantile: p must be in (0, 1)");
  // CDF of chi-square(6): 1 - exp(-x/2) (1 + x/2 + x^2/8), increasing: bisect.
  const auto cdf = [](double x) { return 1 - std::exp(-x / 2) * (1 + x / 2 + x * x / 8); };
  double lo = 0, hi = 1;
  while (cdf(hi) < p) hi *= 2;
  for (int it = 0; it < 200 && hi - lo > 1e-12 * hi; ++it) {
    const double mid = 0.5 * (lo + hi);
    (cdf(mid) < p ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

namespace {

// A set of loop indices as bits.
class Bits {
 public:
  explicit Bits(size_t n) : w_((n + 63) / 64, 0) {}
  void Set(size_t i) { w_[i / 64] |= uint64_t{1} << (i % 64); }
  bool Test(size_t i) const { return (w_[i / 64] >> (i % 64)) & 1; }
  void And(const Bits& o) {
    for (size_t k = 0; k < w_.size(); ++k) w_[k] &= o.w_[k];
  }
  size_t CountAnd(const Bits& o) const {
    size_t n = 0;
    for (size_t k = 0; k < w_.size(); ++k) n += static_cast<size_t>(__builtin_popcountll(w_[k] & o.w_[k]));
    return n;
  }
  bool Any() const {
    for (uint64_t x : w_)
      if (x) return true;
    return false;
  }

 private:
  std::vector<uint64_t> w_;
};

}  // namespace

std::vector<size_t> LargestConsistentSet(const std::vector<std::vector<char>>& consistent,
                                         const std::vector<std::vector<double>>& cost) {
  const size_t n = consistent.size();
  std::vector<Bits> adj(n, Bits(n));
  std::vector<size_t> degree(n, 0);
  for (size_t i = 0; i < n; ++i)
    for (size_t j = 0; j < n; ++j)
      if (i != j && consistent[i][j]) adj[i].Set(j), ++degree[i];
  // Starts by decreasing degree (then index): a start whose degree + 1 cannot beat the best is skipped.
  std::vector<size_t> order(n);
  for (size_t i = 0; i < n; ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(), [&](size_t x, size_t y) { return degree[x] > degree[y]; });
  std::vector<size_t> best;
  double best_cost = 0;
  for (size_t s : order) {
    if (degree[s] + 1 < best.size()) break;
    std::vector<size_t> clique = {s};
    Bits left = adj[s];
    while (left.Any()) {
      size_t pick = n, pick_links = 0;
      for (size_t u = 0; u < n; ++u) {
        if (!left.Test(u)) continue;
        const size_t links = adj[u].CountAnd(left);
        if (pick == n || links > pick_links) pick = u, pick_links = links;
      }
      clique.push_back(pick);
      left.And(adj[pick]);
    }
    std::sort(clique.begin(), clique.end());
    double total = 0;
    for (size_t p = 0; p < clique.size(); ++p)
      for (size_t q = p + 1; q < clique.size(); ++q) total += cost[clique[p]][clique[q]];
    const bool better = clique.size() > best.size() ||
                        (clique.size() == best.size() && (total < best_cost || (total == best_cost && clique < best)));
    if (better) best = std::move(clique), best_cost = total;
  }
  return best;
}

}  // namespace recon
