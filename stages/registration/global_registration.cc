// Global registration after Rusu, Blodow & Beetz (ICRA 2009, sec. V, sample consensus initial
// alignment) as Open3D runs it (RegistrationRANSACBasedOnFeatureMatching), made fast and stable:
// - correspondences: the most distinctive FPFH of each cloud (Rusu et al. IROS 2008), nearest
//   neighbours by an exact FLANN kd-tree in the descriptors' principal axes, mutual filter;
// - RANSAC (Fischler & Bolles 1981) over 3-point samples: a spread test, the edge-length pre-check
//   (as Open3D's CorrespondenceCheckerBasedOnEdgeLength; a rigid motion keeps
//   distances), an Umeyama fit (1991) whose three residuals must be inliers (Open3D's distance
//   checker), the inlier count on a preview subset with Capel's bail-out (BMVC 2005), then the MSAC
//   cost (Torr & Zisserman 2000) on all correspondences; hypotheses near the most inliers are
//   refined on their inliers before they compete (LO-RANSAC, Chum, Matas & Kittler 2003); the sample
//   count adapts to the best inlier ratio (Hartley & Zisserman eq. 4.18).
#include "stages/registration/global_registration.h"

#include <flann/flann.hpp>
#include <fmt/format.h>

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <random>
#include <unordered_map>
#include <utility>

#include "pipeline/core/random.h"

namespace recon {

void GlobalOptions::Describe(OptionVisitor& v) {
  v.Field("mutual", &mutual, Any().Doc("keep only FPFH correspondences that are each other's nearest neighbour"));
  v.Field("distinctive_fraction", &distinctive_fraction,
          Range(0.01, 1).Doc("fraction of each cloud's points matched: those whose FPFH is farthest from the mean"));
  v.Field("max_iterations", &max_iterations, Range(1, 1e7).Doc("cap on the 3-point samples drawn, count"));
  v.Field("confidence", &confidence,
          Range(0.5, 0.999999).Doc("probability that some drawn sample is all inliers, sets the sample count"));
  v.Field("distance_factor", &distance_factor,
          Range(0.1, 100).Doc("inlier distance as a multiple of the clouds' voxel size, factor"));
  v.Field("edge_similarity", &edge_similarity,
          Range(0, 1).Doc("pre-check: shorter / longer of each sample distance in the two clouds, least ratio"));
  v.Field("min_inliers", &min_inliers, Range(3, 1e6).Doc("fewer inlier correspondences and it fails, count"));
}

void GlobalOptions::Check() const {
  CheckSpecs(*this);
}

namespace {

// Sample points closer than this many inlier distances (or triangles lower than it) are degenerate.
constexpr double kMinSpreadFactor = 2.0;
// Hypotheses are scored on this many correspondences first (when there are at least twice as many).
constexpr int kPreviewSize = 256;
// Bail-out margin, in standard deviations of the preview's inlier count at the best ratio.
constexpr double kBailOutSigmas = 3.0;
// Points per kd-tree leaf (measured on teddy in FPFH space: 8-128 within 20%, 32 about the best).
constexpr int kLeafSize = 32;
// Hypotheses with at least this fraction of the most inliers so far are refined (LO-RANSAC).
constexpr double kNearBest = 0.9;
// Principal axes with less variance than this fraction of the largest are constant: dropped.
constexpr double kFlatVariance = 1e-9;
// Least-squares refits of a hypothesis on its inliers, at most.
constexpr int kRefitRounds = 5;


// The descriptors of the points that have a finite point and descriptor, as a dense row matrix.
struct DescriptorRows {
  std::vector<int> point;     // row -> point index
  std::vector<float> values;  // rows x dim
  int dim = kFpfhSize;
};

DescriptorRows UsableDescriptors(const CloudFeatures& c) {
  DescriptorRows rows;
  if (c.fpfh.size() != c.points.size()) return rows;
  for (size_t k = 0; k < c.size(); ++k) {
    // On-demand FPFH keep points without neighbours: their histograms are empty and skipped here.
    if (!c.points[k].allFinite() || !IsUsableFpfh(c.fpfh[k])) continue;
    rows.point.push_back(static_cast<int>(k));
    rows.values.insert(rows.values.end(), c.fpfh[k].begin(), c.fpfh[k].end());
  }
  return rows;
}

// Rotates both clouds' descriptors (together) into their principal axes, largest variance first, and
// drops the axes without variance (FPFH's three sub-histograms each sum to 100). L2 distances do not
// change, so nearest neighbours stay exact, but the kd-tree's splits follow the directions of largest
// spread and FLANN's partial distances (summed in dimension order, abandoned once over the best so
// far) are abandoned early: on TUM teddy the first axis holds 95% of the variance, and the search
// takes 45% of the time it takes on the raw bins (in increasing order of variance: 110%).
void RotateToPrincipalAxes(DescriptorRows* a, DescriptorRows* b) {
  using Rows = Eigen::Map<Eigen::Matrix<float, kFpfhSize, Eigen::Dynamic>>;
  Rows ma(a->values.data(), kFpfhSize, static_cast<Eigen::Index>(a->point.size()));
  Rows mb(b->values.data(), kFpfhSize, static_cast<Eigen::Index>(b->point.size()));
  const double n = static_cast<double>(ma.cols() + mb.cols());
  const Eigen::Matrix<float, kFpfhSize, 1> mean =
      ((ma.cast<double>().rowwise().sum() + mb.cast<double>().rowwise().sum()) / n).cast<float>();
  // Centred in float before the products, so that the covariance does not cancel.
  ma.colwise() -= mean;
  mb.colwise() -= mean;
  Eigen::Matrix<float, kFpfhSize, kFpfhSize> cov = ma * ma.transpose();
  cov.noalias() += mb * mb.transpose();
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, kFpfhSize, kFpfhSize>> eigen(cov.cast<double>());
  const auto& variance = eigen.eigenvalues();  // increasing
  int dim = 0;
  while (dim < kFpfhSize && variance(kFpfhSize - 1 - dim) > kFlatVariance * variance(kFpfhSize - 1)) ++dim;
  const Eigen::MatrixXf to_axes =
      eigen.eigenvectors().rowwise().reverse().leftCols(std::max(dim, 1)).transpose().cast<float>();
  for (auto [rows, m] : {std::make_pair(a, &ma), std::make_pair(b, &mb)}) {
    std::vector<float> rotated(static_cast<size_t>(to_axes.rows() * m->cols()));
    Eigen::Map<Eigen::MatrixXf>(rotated.data(), to_axes.rows(), m->cols()).noalias() = to_axes * *m;
    rows->values.swap(rotated);
    rows->dim = static_cast<int>(to_axes.rows());
  }
}

// Keeps the `fraction` of the rows farthest from the mean histogram (the rows are centred): the
// "unique" features of Rusu, Marton, Blodow & Beetz (IROS 2008, persistence analysis). Planes and
// depth noise give histograms near the mean that match anything; on TUM teddy no correct match
// comes from points beyond 1.5 m, which are 80% of the cloud.
void KeepDistinctive(DescriptorRows* rows, double fraction) {
  const size_t n = rows->point.size(), dim = static_cast<size_t>(rows->dim);
  const size_t keep = std::min(n, static_cast<size_t>(std::ceil(fraction * static_cast<double>(n))));
  if (keep >= n || keep == 0) return;
  std::vector<float> norm(n);
  for (size_t r = 0; r < n; ++r)
    norm[r] = Eigen::Map<const Eigen::VectorXf>(&rows->values[r * dim], static_cast<Eigen::Index>(dim)).squaredNorm();
  std::vector<float> order = norm;
  std::nth_element(order.begin(), order.begin() + static_cast<std::ptrdiff_t>(n - keep), order.end());
  const float threshold = order[n - keep];  // ties at the threshold are all kept
  size_t out = 0;
  for (size_t r = 0; r < n; ++r) {
    if (!(norm[r] >= threshold)) continue;
    rows->point[out] = rows->point[r];
    std::copy_n(&rows->values[r * dim], dim, &rows->values[out * dim]);
    ++out;
  }
  rows->point.resize(out);
  rows->values.resize(out * dim);
}

// An exact kd-tree over descriptor rows (FLANN's single kd-tree: exact and deterministic; it keeps
// its own reordered copy of the rows).
class DescriptorIndex {
 public:
  explicit DescriptorIndex(DescriptorRows& rows)  // FLANN takes non-const pointers, reads only
      : dim_(rows.dim),
        index_(flann::Matrix<float>(rows.values.data(), rows.point.size(), dim_),
               flann::KDTreeSingleIndexParams(kLeafSize)) {
    index_.buildIndex();
  }

  // The nearest row to each query row, and its squared distance.
  std::vector<int> Nearest(DescriptorRows& queries, std::vector<float>* squared_distance) {
    const size_t m = queries.point.size();
    std::vector<int> nearest(m, -1);
    squared_distance->assign(m, 0);
    flann::Matrix<int> index_m(nearest.data(), m, 1);
    flann::Matrix<float> dist_m(squared_distance->data(), m, 1);
    index_.knnSearch(flann::Matrix<float>(queries.values.data(), m, dim_), index_m, dist_m, 1, Exact());
    return nearest;
  }

  // Whether some row is strictly nearer to `query` than sqrt(squared_radius): a nearest neighbour
  // search that starts with that bound, so it prunes from the first node on.
  bool AnyNearer(float* query, float squared_radius) {
    size_t found = 0;
    float dist = 0;
    flann::Matrix<size_t> index_m(&found, 1, 1);
    flann::Matrix<float> dist_m(&dist, 1, 1);
    flann::SearchParams params = Exact();
    params.max_neighbors = 1;
    return index_.radiusSearch(flann::Matrix<float>(query, 1, dim_), index_m, dist_m, squared_radius, params) > 0;
  }

 private:
  static flann::SearchParams Exact() { return flann::SearchParams(flann::FLANN_CHECKS_UNLIMITED, 0, false); }

  size_t dim_;
  flann::Index<flann::L2<float>> index_;
};

// Target points hashed into cubic cells of the inlier distance d: every point within d of q lies in
// the 2 x 2 x 2 cells nearest to q (q's own and, per axis, the neighbour on q's nearer side).
class PointGrid {
 public:
  PointGrid(const std::vector<Eigen::Vector3f>& points, float d) : inv_cell_(1 / d), d2_(d * d) {
    std::vector<std::pair<uint64_t, int>> keyed;
    for (size_t k = 0; k < points.size(); ++k)
      if (points[k].allFinite()) keyed.emplace_back(Key((points[k] * inv_cell_).array().floor()), static_cast<int>(k));
    std::sort(keyed.begin(), keyed.end());
    for (size_t k = 0; k < keyed.size(); ++k) {
      if (k == 0 || keyed[k].first != keyed[k - 1].first) cells_[keyed[k].first] = {static_cast<int>(k), 0};
      ++cells_[keyed[k].first].second;
      points_.push_back(points[keyed[k].second]);
    }
  }

  // Squared distance from q to its nearest point if that is nearer than d, else +inf.
  float NearestSquared(const Eigen::Vector3f& q) const {
    const Eigen::Array3f scaled = q.array() * inv_cell_, cell = scaled.floor();
    const Eigen::Array3f step = ((scaled - cell) < 0.5f).select(-1.0f, Eigen::Array3f::Ones());
    float best = std::numeric_limits<float>::infinity();
    if (!q.allFinite()) return best;
    for (int corner = 0; corner < 8; ++corner) {
      const Eigen::Array3f c(cell.x() + (corner & 1 ? step.x() : 0), cell.y() + (corner & 2 ? step.y() : 0),
                             cell.z() + (corner & 4 ? step.z() : 0));
      const auto it = cells_.find(Key(c));
      if (it == cells_.end()) continue;
      for (int k = it->second.first; k < it->second.first + it->second.second; ++k)
        best = std::min(best, (points_[k] - q).squaredNorm());
    }
    return best < d2_ ? best : std::numeric_limits<float>::infinity();
  }

 private:
  static uint64_t Key(const Eigen::Array3f& cell) {
    const auto bits = [](float c) { return static_cast<uint64_t>(static_cast<int64_t>(c) + (1 << 20)) & 0x1fffff; };
    return bits(cell.x()) << 42 | bits(cell.y()) << 21 | bits(cell.z());
  }

  float inv_cell_, d2_;
  std::unordered_map<uint64_t, std::pair<int, int>> cells_;  // cell -> (first, count) in points_
  std::vector<Eigen::Vector3f> points_;                      // grouped by cell
};

// The correspondences' points as structure of arrays (the scoring loop vectorises over them).
struct MatchPoints {
  std::vector<float> sx, sy, sz, tx, ty, tz;

  int size() const { return static_cast<int>(sx.size()); }
  Eigen::Vector3d Source(int k) const { return {sx[k], sy[k], sz[k]}; }
  Eigen::Vector3d Target(int k) const { return {tx[k], ty[k], tz[k]}; }
};

// The usable correspondences in a random order (so that any prefix is a uniform preview subset).
MatchPoints ShuffledMatches(const CloudFeatures& target, const CloudFeatures& source,
                            const std::vector<FeatureMatch>& matches, std::mt19937_64& rng) {
  std::vector<FeatureMatch> usable;
  for (const FeatureMatch& c : matches) {
    if (c.source < 0 || c.target < 0 || c.source >= static_cast<int>(source.size()) ||
        c.target >= static_cast<int>(target.size()))
      continue;
    if (source.points[c.source].allFinite() && target.points[c.target].allFinite()) usable.push_back(c);
  }
  for (size_t k = usable.size(); k > 1; --k)  // Fisher-Yates
    std::swap(usable[k - 1], usable[UniformIndex(rng, k)]);
  MatchPoints m;
  for (const FeatureMatch& c : usable) {
    const Eigen::Vector3f& ps = source.points[c.source];
    const Eigen::Vector3f& pt = target.points[c.target];
    m.sx.push_back(ps.x()), m.sy.push_back(ps.y()), m.sz.push_back(ps.z());
    m.tx.push_back(pt.x()), m.ty.push_back(pt.y()), m.tz.push_back(pt.z());
  }
  return m;
}

// Inlier count of a hypothesis and its MSAC cost, sum_k min(r_k^2, d^2) (Torr & Zisserman 2000).
struct Score {
  int count = 0;
  double cost = std::numeric_limits<double>::infinity();
};

// Scores T_target_source on the correspondences [begin, end).
Score Evaluate(const MatchPoints& m, const Eigen::Isometry3d& T, float max_d2, int begin, int end) {
  const Eigen::Matrix3f R = T.linear().cast<float>();
  const Eigen::Vector3f t = T.translation().cast<float>();
  int count = 0;
  float cost = 0;  // summed per range in a fixed order: deterministic
  for (int k = begin; k < end; ++k) {
    const float dx = R(0, 0) * m.sx[k] + R(0, 1) * m.sy[k] + R(0, 2) * m.sz[k] + t.x() - m.tx[k];
    const float dy = R(1, 0) * m.sx[k] + R(1, 1) * m.sy[k] + R(1, 2) * m.sz[k] + t.y() - m.ty[k];
    const float dz = R(2, 0) * m.sx[k] + R(2, 1) * m.sy[k] + R(2, 2) * m.sz[k] + t.z() - m.tz[k];
    const float d2 = dx * dx + dy * dy + dz * dz;
    const bool inlier = d2 < max_d2;
    count += inlier;
    cost += inlier ? d2 : max_d2;
  }
  return {count, cost};
}

std::vector<int> Inliers(const MatchPoints& m, const Eigen::Isometry3d& T, double max_d2) {
  std::vector<int> in;
  for (int k = 0; k < m.size(); ++k)
    if ((T * m.Source(k) - m.Target(k)).squaredNorm() < max_d2) in.push_back(k);
  return in;
}

// Least-squares rigid motion on the given correspondences (Umeyama 1991, without scale).
Eigen::Isometry3d FitRigid(const MatchPoints& m, const std::vector<int>& idx) {
  Eigen::Matrix3Xd src(3, idx.size()), dst(3, idx.size());
  for (size_t k = 0; k < idx.size(); ++k) {
    src.col(static_cast<Eigen::Index>(k)) = m.Source(idx[k]);
    dst.col(static_cast<Eigen::Index>(k)) = m.Target(idx[k]);
  }
  return Eigen::Isometry3d(Eigen::Matrix4d(Eigen::umeyama(src, dst, false)));
}

// Refits T on its inliers (Umeyama) while that lowers the MSAC cost.
void Refine(const MatchPoints& m, float max_d2, Eigen::Isometry3d* T, Score* score) {
  for (int round = 0; round < kRefitRounds; ++round) {
    const std::vector<int> inliers = Inliers(m, *T, max_d2);
    if (inliers.size() < 3) return;
    const Eigen::Isometry3d refit = FitRigid(m, inliers);
    const Score s = Evaluate(m, refit, max_d2, 0, m.size());
    if (!(s.cost < score->cost)) return;
    *T = refit;
    *score = s;
  }
}

// A sample fixes the rotation only if its points are apart and not nearly on a line: every pairwise
// distance and the triangle's smallest height (2 area / longest side) reach `spread`.
bool WellSpread(const Eigen::Vector3d p[3], double spread) {
  const double d01 = (p[0] - p[1]).norm(), d02 = (p[0] - p[2]).norm(), d12 = (p[1] - p[2]).norm();
  const double longest = std::max({d01, d02, d12});
  if (!(std::min({d01, d02, d12}) >= spread)) return false;
  return (p[1] - p[0]).cross(p[2] - p[0]).norm() >= spread * longest;
}

// Open3D's edge-length checker: for every pair, min(d_s, d_t) >= similarity * max(d_s, d_t).
// (rigid_ransac.h's PairwiseDistancesAgree with tolerance 0 and relative 1 - similarity.)
bool EdgesAgree(const Eigen::Vector3d s[3], const Eigen::Vector3d t[3], double similarity) {
  constexpr int kPairs[3][2] = {{0, 1}, {0, 2}, {1, 2}};
  for (const auto& p : kPairs) {
    const double ds = (s[p[0]] - s[p[1]]).norm(), dt = (t[p[0]] - t[p[1]]).norm();
    if (!(std::min(ds, dt) >= similarity * std::max(ds, dt))) return false;
  }
  return true;
}

// N = log(1 - p) / log(1 - w^3), the samples needed to draw an all-inlier one with probability p.
int RequiredSamples(double inlier_ratio, double confidence, int cap) {
  const double w3 = inlier_ratio * inlier_ratio * inlier_ratio;
  if (!(w3 > 0)) return cap;
  if (w3 >= 1) return 1;
  const double n = std::log(1 - confidence) / std::log1p(-w3);
  return n >= cap ? cap : std::max(1, static_cast<int>(std::ceil(n)));
}

GlobalResult Failed(GlobalResult r, std::string reason) {
  r.ok = false;
  r.reason = std::move(reason);
  return r;
}

// Why the clouds cannot be registered, or empty.
std::string Unusable(const CloudFeatures& c, const char* name) {
  if (c.size() == 0) return fmt::format("the {} cloud is empty", name);
  if (c.fpfh.size() != c.points.size())
    return fmt::format("the {} cloud has {} points but {} FPFH descriptors", name, c.size(), c.fpfh.size());
  if (!(c.voxel_size > 0)) return fmt::format("the {} cloud has no voxel size", name);
  return {};
}

}  // namespace

std::vector<FeatureMatch> MatchFpfh(const CloudFeatures& target, const CloudFeatures& source,
                                    const GlobalOptions& options) {
  DescriptorRows t = UsableDescriptors(target), s = UsableDescriptors(source);
  std::vector<FeatureMatch> matches;
  if (t.point.empty() || s.point.empty()) return matches;
  RotateToPrincipalAxes(&t, &s);
  KeepDistinctive(&t, options.distinctive_fraction);
  KeepDistinctive(&s, options.distinctive_fraction);
  const bool mutual = options.mutual;
  std::vector<float> d2;
  const std::vector<int> s_to_t = DescriptorIndex(t).Nearest(s, &d2);
  // Mutual filter: for each target row that was hit, the nearest of the source rows that hit it
  // (the first on ties) is its mutual partner unless another source row is strictly nearer.
  std::vector<int> partner(t.point.size(), -1);
  if (mutual) {
    for (size_t row = 0; row < s_to_t.size(); ++row) {
      int& p = partner[s_to_t[row]];
      if (p < 0 || d2[row] < d2[p]) p = static_cast<int>(row);
    }
    DescriptorIndex source_index(s);
    for (size_t row = 0; row < partner.size(); ++row)
      if (partner[row] >= 0 && source_index.AnyNearer(&t.values[row * t.dim], d2[partner[row]])) partner[row] = -1;
  }
  for (size_t row = 0; row < s_to_t.size(); ++row)
    if (!mutual || partner[s_to_t[row]] == static_cast<int>(row))
      matches.push_back({s.point[row], t.point[s_to_t[row]]});
  return matches;
}

GlobalResult AlignMatches(const CloudFeatures& target, const CloudFeatures& source,
                          const std::vector<FeatureMatch>& matches, const GlobalOptions& options, uint64_t seed) {
  GlobalResult r;
  for (const std::string& why : {Unusable(target, "target"), Unusable(source, "source")})
    if (!why.empty()) return Failed(r, why);
  const double max_d = options.distance_factor * std::max(target.voxel_size, source.voxel_size);
  const double max_d2 = max_d * max_d;
  std::mt19937_64 rng(seed);
  const MatchPoints m = ShuffledMatches(target, source, matches, rng);
  const int n = m.size();
  r.correspondences = n;
  if (n < 3) return Failed(r, fmt::format("only {} FPFH correspondences", n));
  const double spread = kMinSpreadFactor * max_d;
  const int preview = n >= 2 * kPreviewSize ? kPreviewSize : n;
  int most_inliers = 0;  // sets the sample count
  Score best;            // the least MSAC cost
  Eigen::Isometry3d best_T = Eigen::Isometry3d::Identity();
  int needed = options.max_iterations, degenerate = 0, fitted = 0;
  while (r.iterations < needed) {
    ++r.iterations;
    int s[3];
    s[0] = static_cast<int>(UniformIndex(rng, n));
    do s[1] = static_cast<int>(UniformIndex(rng, n));
    while (s[1] == s[0]);
    do s[2] = static_cast<int>(UniformIndex(rng, n));
    while (s[2] == s[0] || s[2] == s[1]);
    const Eigen::Vector3d ps[3] = {m.Source(s[0]), m.Source(s[1]), m.Source(s[2])};
    const Eigen::Vector3d pt[3] = {m.Target(s[0]), m.Target(s[1]), m.Target(s[2])};
    if (!WellSpread(ps, spread)) {  // also catches a point used twice
      ++degenerate;
      continue;
    }
    if (!EdgesAgree(ps, pt, options.edge_similarity)) {
      ++r.rejected_by_precheck;
      continue;
    }
    Eigen::Matrix3d src, dst;
    for (int j = 0; j < 3; ++j) src.col(j) = ps[j], dst.col(j) = pt[j];
    const Eigen::Isometry3d T(Eigen::Matrix4d(Eigen::umeyama(src, dst, false)));
    if (!((T * ps[0] - pt[0]).squaredNorm() < max_d2 && (T * ps[1] - pt[1]).squaredNorm() < max_d2 &&
          (T * ps[2] - pt[2]).squaredNorm() < max_d2))
      continue;
    ++fitted;
    Score score = Evaluate(m, T, static_cast<float>(max_d2), 0, preview);
    if (preview < n) {
      // Capel's bail-out: a hypothesis as good as the best would show about w_best x preview inliers.
      const double w = static_cast<double>(most_inliers) / n, expected = w * preview;
      if (score.count < expected - kBailOutSigmas * std::sqrt(expected * (1 - w))) continue;
      const Score rest = Evaluate(m, T, static_cast<float>(max_d2), preview, n);
      score.count += rest.count;
      score.cost += rest.cost;
    }
    if (score.count > most_inliers) {
      most_inliers = score.count;
      needed = std::min(
          needed, RequiredSamples(static_cast<double>(most_inliers) / n, options.confidence, options.max_iterations));
    }
    // LO-RANSAC (Chum, Matas & Kittler 2003): hypotheses near the best are refined before they compete.
    if (score.count < kNearBest * most_inliers) continue;
    Eigen::Isometry3d refined = T;
    Refine(m, static_cast<float>(max_d2), &refined, &score);
    if (!(score.cost < best.cost)) continue;
    best = score;
    best_T = refined;
  }
  if (fitted == 0)
    return Failed(r, fmt::format("no 3-point sample passed the checks in {} draws ({} degenerate, {} rejected by "
                                 "the edge-length pre-check, the rest by their own residuals)",
                                 r.iterations, degenerate, r.rejected_by_precheck));

  r.T_target_source = best_T;
  r.inliers = best.count;
  const PointGrid grid(target.points, static_cast<float>(max_d));
  // Fitness and RMSE over all source points.
  const Eigen::Isometry3f T = r.T_target_source.cast<float>();
  double sum = 0;
  int near = 0;
  for (const Eigen::Vector3f& p : source.points) {
    const float d2 = grid.NearestSquared(T * p);
    if (!(d2 < std::numeric_limits<float>::infinity())) continue;
    ++near;
    sum += d2;
  }
  r.fitness = static_cast<double>(near) / static_cast<double>(source.size());
  r.rmse = near > 0 ? std::sqrt(sum / near) : 0;
  if (r.inliers < options.min_inliers)
    return Failed(
        r, fmt::format("only {} inliers of {} correspondences (min_inliers {})", r.inliers, n, options.min_inliers));
  r.ok = true;
  return r;
}

GlobalResult AlignGlobal(const CloudFeatures& target, const CloudFeatures& source, const GlobalOptions& options,
                         uint64_t seed) {
  GlobalResult r;
  // Clouds built with cloud.fpfh "on_demand" get their FPFH here, on copies.
  std::optional<CloudFeatures> target_copy, source_copy;
  const auto with_fpfh = [](const CloudFeatures& c, std::optional<CloudFeatures>* copy) -> const CloudFeatures* {
    if (c.has_fpfh() || !(c.fpfh_radius > 0)) return &c;
    EnsureFpfh(&copy->emplace(c));
    return &**copy;
  };
  const CloudFeatures* t = with_fpfh(target, &target_copy);
  const CloudFeatures* s = with_fpfh(source, &source_copy);
  for (const std::string& why : {Unusable(*t, "target"), Unusable(*s, "source")})
    if (!why.empty()) return Failed(r, why);
  return AlignMatches(*t, *s, MatchFpfh(*t, *s, options), options, seed);
}

}  // namespace recon
