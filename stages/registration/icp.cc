// ICP as in KISS-ICP (Vizzo et al., RA-L 2023): a voxel hash of the target answers nearest-neighbour
// queries (27 cells of side = the maximum correspondence distance), and a Gauss-Newton step on SE(3)
// is solved per iteration, coarse to fine. Both clouds are expressed in double inside a level.
//   point-to-plane (Chen & Medioni 1992):  r_G = n_p . (T q - p)
//   coloured (Park, Zhou & Koltun, ICCV 2017): r_C = C(p) + d_p . (T q - p) - C(q), the target's
//     intensity linearised on p's tangent plane: d_p lies in that plane, so d_p . (f(Tq) - p) =
//     d_p . (Tq - p) for the projection f; E = (1 - delta) E_C + delta E_G, i.e. rows weighted
//     sqrt(1 - delta) and sqrt(delta).
// Coloured ICP uses the photometric rows at the finest level only (rough alignment first, precise last):
// the coarse levels bring the clouds together with geometry, because far from convergence the
// linearised intensity points to the wrong period of a repetitive texture (a 10 cm / 5 degree start
// on the test's sinusoidal room ends 30 cm off with colour at every level).
// Jacobians are for edge.h's right perturbation T Exp(rho, phi): d(Tq)/d rho = R, d(Tq)/d phi = -R [q]x,
// so for a row a^T (Tq - p), with m = R^T a:  J = [m^T, (q x m)^T].
#include "stages/registration/icp.h"
#include "pipeline/core/depth_noise.h"

#include <Eigen/Eigenvalues>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <utility>
#include <vector>

#include <fmt/format.h>

namespace recon {

void IcpOptions::Describe(OptionVisitor& v) {
  v.Field("method", &method,
          OneOf({"point_to_plane", "coloured"}).Doc("cost: point-to-plane, or Park et al.'s coloured ICP"));
  v.Field("voxel_levels", &voxel_levels, Range(1e-3, 1).Doc("voxel sizes of the levels, coarse to fine, m"));
  v.Field("max_iterations", &max_iterations, Range(1, 1000).Doc("Gauss-Newton iterations per level"));
  v.Field("max_correspondence_factor", &max_correspondence_factor,
          Range(0.5, 20).Doc("max correspondence distance as a multiple of the level's voxel size, 1"));
  v.Field("lambda_geometric", &lambda_geometric,
          Range(0, 1).Doc("delta of Park et al., weight of the geometric term, 1"));
  v.Field("convergence", &convergence,
          Range(1e-12, 1e-1).Doc("a level stops when the update is below this, m and rad"));
  v.Field("min_fitness", &min_fitness, Range(0, 1).Doc("fraction of source points with a correspondence needed, 1"));
  v.Field("max_rmse", &max_rmse, Range(1e-6, 1).Doc("largest inlier RMSE accepted at the finest level, m"));
  v.Field("depth_weighting", &depth_weighting, Any().Doc("weight residuals by the inverse depth-noise variance"));
  v.Field("effective_points", &effective_points,
          Range(1, 1e9).Doc("correspondences the information counts as independent, at most"));
}

void IcpOptions::Check() const {
  CheckSpecs(*this);
  if (voxel_levels.empty()) throw OptionError("voxel_levels", "needs at least one voxel size (m)");
  for (size_t k = 0; k < voxel_levels.size(); ++k) {
    if (!(voxel_levels[k] > 0 && std::isfinite(voxel_levels[k])))
      throw OptionError("voxel_levels", "voxel sizes must be positive (m)");
    if (k > 0 && !(voxel_levels[k] < voxel_levels[k - 1]))
      throw OptionError("voxel_levels", "voxel sizes must decrease, coarse to fine (m)");
  }
  if (max_iterations < 1) throw OptionError("max_iterations", "must be >= 1");
  if (!(max_correspondence_factor > 0)) throw OptionError("max_correspondence_factor", "must be > 0");
  if (!(convergence > 0)) throw OptionError("convergence", "must be > 0 (m and rad)");
  if (!(max_rmse > 0)) throw OptionError("max_rmse", "must be > 0 (m)");
}

namespace {

using Vector6d = Eigen::Matrix<double, 6, 1>;
using Matrix6d = Eigen::Matrix<double, 6, 6>;
using CellKey = uint64_t;

constexpr size_t kMinPoints = 10;        // fewer valid points: no registration
constexpr int kMinCorrespondences = 6;   // a 6-DoF step needs at least this many rows
constexpr double kCellLimit = 1 << 20;   // cell coordinates are packed in 21 bits each
constexpr CellKey kEmptySlot = ~CellKey{0};
// Directions of the (centred, scaled) Gauss-Newton Hessian with an eigenvalue below this fraction of
// the largest are degenerate: the step leaves them alone (see GaussNewtonStep).
constexpr double kDegenerateRatio = 5e-3;

// The cell of p in a grid of side 1 / inv_cell, packed, and optionally p's place in it (in [0, 1)^3);
// false when p is not finite or off the grid.
bool CellOf(const Eigen::Vector3d& p, double inv_cell, CellKey* key, Eigen::Vector3d* fraction = nullptr) {
  const Eigen::Vector3d x = p * inv_cell;
  const Eigen::Vector3d c = x.array().floor();
  *key = 0;
  for (int a = 0; a < 3; ++a) {
    if (!(std::abs(c[a]) < kCellLimit - 2)) return false;  // also false for NaN
    *key = (*key << 21) | static_cast<CellKey>(static_cast<int64_t>(c[a]) + (1 << 20));
  }
  if (fraction) *fraction = x - c;
  return true;
}

// Sorts (cell, index) pairs built in increasing index order into (cell, index) order, as std::sort
// would: a stable least-significant-digit radix sort by the cell, 8 bits per pass, skipping the
// passes whose byte all keys share (cells of one cloud span a few hundred per axis). ~4x faster than
// std::sort on the 10^4 pairs of a level, where the sorts were an eighth of the registration's time.
void SortByCell(std::vector<std::pair<CellKey, int>>* keyed) {
  const size_t n = keyed->size();
  if (n < 64) {
    std::sort(keyed->begin(), keyed->end());
    return;
  }
  std::vector<std::pair<CellKey, int>> buffer(n);
  auto* from = keyed;
  auto* to = &buffer;
  for (int shift = 0; shift < 64; shift += 8) {
    size_t count[256] = {};
    for (const auto& kv : *from) ++count[(kv.first >> shift) & 0xff];
    if (count[((*from)[0].first >> shift) & 0xff] == n) continue;  // one byte value: nothing to do
    size_t offset = 0;
    for (size_t& c : count) {
      const size_t here = c;
      c = offset;
      offset += here;
    }
    for (const auto& kv : *from) (*to)[count[(kv.first >> shift) & 0xff]++] = kv;
    std::swap(from, to);
  }
  if (from != keyed) keyed->swap(buffer);
}

// Points bucketed into cubic cells, stored contiguously cell by cell; an open-addressing table
// (Fibonacci hashing, linear probing) maps a cell to its run.
class VoxelHash {
 public:
  VoxelHash(const std::vector<Eigen::Vector3d>& points, double cell) : cell_(cell), inv_cell_(1 / cell) {
    std::vector<std::pair<CellKey, int>> keyed;
    keyed.reserve(points.size());
    CellKey key = 0;
    for (size_t i = 0; i < points.size(); ++i)
      if (CellOf(points[i], inv_cell_, &key)) keyed.emplace_back(key, static_cast<int>(i));
    SortByCell(&keyed);
    int bits = 4;
    while ((size_t{1} << bits) < 2 * keyed.size()) ++bits;
    shift_ = 64 - bits;
    slots_.assign(size_t{1} << bits, Slot());
    sorted_.reserve(keyed.size());
    index_.reserve(keyed.size());
    for (size_t k = 0; k < keyed.size(); ++k) {
      if (k == 0 || keyed[k].first != keyed[k - 1].first) {
        size_t s = Home(keyed[k].first);
        while (slots_[s].key != kEmptySlot) s = (s + 1) & (slots_.size() - 1);
        slots_[s] = {keyed[k].first, static_cast<uint32_t>(k), static_cast<uint32_t>(k)};
        last_ = s;
      }
      ++slots_[last_].end;
      sorted_.push_back(points[keyed[k].second]);
      index_.push_back(keyed[k].second);
    }
  }

  // The index of the point nearest q within max_distance (<= the cell side), or -1; *d2 = its squared
  // distance. Per axis the cells are visited own, nearer neighbour, farther neighbour: their distances
  // from q grow in that order, so each loop stops at the first one beyond the best so far.
  int Nearest(const Eigen::Vector3d& q, double max_distance, double* d2) const {
    CellKey key = 0;
    Eigen::Vector3d f;
    if (!CellOf(q, inv_cell_, &key, &f)) return -1;
    double gap2[3][3];   // squared distance from q to the cell slab, per axis, in visiting order
    int64_t step[3][3];  // the key offset of that slab
    constexpr int64_t kStride[3] = {int64_t{1} << 42, int64_t{1} << 21, 1};
    for (int a = 0; a < 3; ++a) {
      const bool low = f[a] < 0.5;  // the lower neighbour is the nearer one
      const double near = (low ? f[a] : 1 - f[a]) * cell_, far = (low ? 1 - f[a] : f[a]) * cell_;
      gap2[a][0] = 0, gap2[a][1] = near * near, gap2[a][2] = far * far;
      step[a][0] = 0, step[a][1] = low ? -kStride[a] : kStride[a], step[a][2] = -step[a][1];
    }
    double best = max_distance * max_distance;
    int best_i = -1;
    for (int z = 0; z < 3 && gap2[2][z] < best; ++z)
      for (int y = 0; y < 3 && gap2[2][z] + gap2[1][y] < best; ++y)
        for (int x = 0; x < 3 && gap2[2][z] + gap2[1][y] + gap2[0][x] < best; ++x) {
          // Unsigned wrap-around adds the signed offsets field by field (no field leaves its range).
          const Slot* slot = Find(key + static_cast<CellKey>(step[0][x] + step[1][y] + step[2][z]));
          if (!slot) continue;
          for (uint32_t i = slot->begin; i < slot->end; ++i) {
            const double d = (sorted_[i] - q).squaredNorm();
            if (d < best) best = d, best_i = index_[i];
          }
        }
    *d2 = best;
    return best_i;
  }

 private:
  struct Slot {
    CellKey key = kEmptySlot;
    uint32_t begin = 0, end = 0;
  };
  size_t Home(CellKey key) const { return static_cast<size_t>((key * 0x9E3779B97F4A7C15ull) >> shift_); }
  const Slot* Find(CellKey key) const {
    for (size_t s = Home(key);; s = (s + 1) & (slots_.size() - 1)) {
      if (slots_[s].key == key) return &slots_[s];
      if (slots_[s].key == kEmptySlot) return nullptr;
    }
  }

  double cell_, inv_cell_;
  int shift_ = 60;
  size_t last_ = 0;
  std::vector<Slot> slots_;
  std::vector<Eigen::Vector3d> sorted_;  // the points, cell by cell
  std::vector<int> index_;               // their indices in the input
};

// One level's cloud: the valid points only, in double.
struct LevelCloud {
  std::vector<Eigen::Vector3d> points, normals, gradients;
  std::vector<double> intensity;
};

// Indices of the points whose used attributes are all finite: the point, and the normal and gradient
// (target) or the intensity (coloured ICP).
std::vector<int> ValidPoints(const CloudFeatures& c, bool is_target, bool coloured) {
  std::vector<int> valid;
  for (size_t i = 0; i < c.size(); ++i) {
    bool ok = c.points[i].allFinite();
    if (is_target) ok = ok && c.normals[i].allFinite() && c.normals[i].squaredNorm() > 0.25f;
    if (coloured) ok = ok && std::isfinite(c.intensity[i]);
    if (coloured && is_target) ok = ok && c.colour_gradient[i].allFinite();
    if (ok) valid.push_back(static_cast<int>(i));
  }
  return valid;
}

// Voxel downsampling to side v, keeping in each voxel the point nearest the voxel's centroid (lowest
// index on ties) with its attributes: deterministic, and attributes stay measured ones. A cloud built
// at v or finer is used as is.
LevelCloud Downsample(const CloudFeatures& c, const std::vector<int>& valid, double v) {
  std::vector<int> keep;
  if (v <= c.voxel_size * (1 + 1e-6)) {
    keep = valid;
  } else {
    std::vector<std::pair<CellKey, int>> keyed;
    keyed.reserve(valid.size());
    CellKey key = 0;
    for (int i : valid)
      if (CellOf(c.points[i].cast<double>(), 1 / v, &key)) keyed.emplace_back(key, i);
    SortByCell(&keyed);
    const size_t n = keyed.size();
    for (size_t b = 0, e = 0; b < n; b = e) {
      e = b + 1;
      while (e < n && keyed[e].first == keyed[b].first) ++e;
      Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
      for (size_t k = b; k < e; ++k) centroid += c.points[keyed[k].second].cast<double>();
      centroid /= static_cast<double>(e - b);
      int best = keyed[b].second;
      double best_d2 = (c.points[best].cast<double>() - centroid).squaredNorm();
      for (size_t k = b + 1; k < e; ++k) {
        const double d2 = (c.points[keyed[k].second].cast<double>() - centroid).squaredNorm();
        if (d2 < best_d2) best_d2 = d2, best = keyed[k].second;
      }
      keep.push_back(best);
    }
  }
  LevelCloud out;
  const bool has_normals = c.normals.size() == c.size();
  const bool has_intensity = c.intensity.size() == c.size();
  const bool has_gradient = c.colour_gradient.size() == c.size();
  out.points.reserve(keep.size());
  if (has_normals) out.normals.reserve(keep.size());
  if (has_intensity) out.intensity.reserve(keep.size());
  if (has_gradient) out.gradients.reserve(keep.size());
  for (int i : keep) {
    out.points.push_back(c.points[i].cast<double>());
    if (has_normals) out.normals.push_back(c.normals[i].cast<double>().normalized());
    if (has_intensity) out.intensity.push_back(c.intensity[i]);
    if (has_gradient) out.gradients.push_back(c.colour_gradient[i].cast<double>());
  }
  return out;
}

// The row a^T (Tq - p) differentiated for the right perturbation: [m^T, (q x m)^T], m = R^T a.
Vector6d Row(const Eigen::Matrix3d& R, const Eigen::Vector3d& q, const Eigen::Vector3d& a) {
  const Eigen::Vector3d m = R.transpose() * a;
  Vector6d J;
  J << m, q.cross(m);
  return J;
}

// T Exp(delta) with the retraction Exp(rho, phi) = (Exp_SO3(phi), rho): first-order equal to the
// SE(3) exponential, which is all Gauss-Newton and edge.h's information need.
Eigen::Isometry3d Retract(const Eigen::Isometry3d& T, const Vector6d& delta) {
  Eigen::Isometry3d step = Eigen::Isometry3d::Identity();
  const Eigen::Vector3d phi = delta.tail<3>();
  if (phi.norm() > 0) step.linear() = Eigen::AngleAxisd(phi.norm(), phi.normalized()).toRotationMatrix();
  step.translation() = delta.head<3>();
  return T * step;
}

// One Gauss-Newton step of the level's cost at T; false when there are too few correspondences or the
// step is not finite. Correspondences are weighted by Tukey's biweight of r_G with c = max_distance:
// the distance gate made smooth, so points crossing it do not jolt the solution.
// The 6x6 system is solved by eigen-decomposition in coordinates that make its eigenvalues comparable:
// the rotation about the source points' centre c (rho' = rho + phi x c, so the rows use q - c) and
// scaled by their RMS radius (metres of motion). Directions whose eigenvalue is below kDegenerateRatio
// x the largest get no update (solution remapping, Zhang, Kaess & Singh, ICRA 2016): a plane's
// in-plane motion under point-to-plane stays at the initial guess instead of drifting with the
// normals' noise, while coloured ICP, whose photometric rows see it, moves it.
// The normal equations of a range of source points (GaussNewtonStep's terms, in point order).
struct NormalEquations {
  Matrix6d H = Matrix6d::Zero();
  Vector6d b = Vector6d::Zero();
  int n = 0;
};

NormalEquations Accumulate(const LevelCloud& target, const LevelCloud& source, const VoxelHash& grid,
                           double max_distance, bool coloured, double delta_geometric, const DepthNoise* depth_weighting,
                           const Eigen::Vector3d& centre, const Eigen::Isometry3d& T, size_t begin, size_t end) {
  NormalEquations ne;
  Matrix6d& H = ne.H;
  Vector6d& b = ne.b;
  const Eigen::Matrix3d R = T.linear();
  for (size_t k = begin; k < end; ++k) {
    const Eigen::Vector3d& q = source.points[k];
    const Eigen::Vector3d s = T * q;
    double d2 = 0;
    const int i = grid.Nearest(s, max_distance, &d2);
    if (i < 0) continue;
    const Eigen::Vector3d e = s - target.points[i];
    const double r_g = target.normals[i].dot(e);
    const double u = r_g / max_distance;
    double w = (1 - u * u) * (1 - u * u);
    if (depth_weighting != nullptr) {
      // Inverse variance of the two depths (relative to 1 m): far Kinect depth is noisier and, worse,
      // carries a fixed-pattern distortion of the sensor that pulls ICP towards a biased pose.
      const double sp = depth_weighting->Sigma(target.points[i].z()), sq = depth_weighting->Sigma(q.z());
      const double s1 = depth_weighting->Sigma(1.0);
      w *= 2 * s1 * s1 / (sp * sp + sq * sq);
    }
    const Vector6d J_g = Row(R, q - centre, target.normals[i]);
    if (coloured) {
      const double r_c = target.intensity[i] + target.gradients[i].dot(e) - source.intensity[k];
      const Vector6d J_c = Row(R, q - centre, target.gradients[i]);
      H.noalias() += (w * delta_geometric) * J_g * J_g.transpose();
      H.noalias() += (w * (1 - delta_geometric)) * J_c * J_c.transpose();
      b.noalias() += (w * delta_geometric * r_g) * J_g + (w * (1 - delta_geometric) * r_c) * J_c;
    } else {
      H.noalias() += w * J_g * J_g.transpose();
      b.noalias() += (w * r_g) * J_g;
    }
    ++ne.n;
  }
  return ne;
}

bool GaussNewtonStep(const LevelCloud& target, const LevelCloud& source, const VoxelHash& grid, double max_distance,
                     bool coloured, double delta_geometric, const DepthNoise* depth_weighting, const Eigen::Vector3d& centre,
                     double radius, const Eigen::Isometry3d& T, Vector6d* step) {
  // Fixed chunks of source points accumulated in parallel and summed in chunk order: the sums, and
  // so the step, are the same for any thread count.
  constexpr size_t kChunk = 1024;
  const size_t points = source.points.size(), chunks = (points + kChunk - 1) / kChunk;
  std::vector<NormalEquations> parts(chunks);
  tbb::parallel_for(tbb::blocked_range<size_t>(0, chunks, 1), [&](const tbb::blocked_range<size_t>& r) {
    for (size_t c = r.begin(); c != r.end(); ++c)
      parts[c] = Accumulate(target, source, grid, max_distance, coloured, delta_geometric, depth_weighting, centre, T,
                            c * kChunk, std::min(points, (c + 1) * kChunk));
  });
  Matrix6d H = Matrix6d::Zero();
  Vector6d b = Vector6d::Zero();
  int n = 0;
  for (const NormalEquations& p : parts) {
    H += p.H;
    b += p.b;
    n += p.n;
  }
  if (n < kMinCorrespondences) return false;
  Vector6d scale;  // delta' = S delta_s: minimise 1/2 delta_s^T (S H S) delta_s + (S b)^T delta_s
  scale << 1, 1, 1, Eigen::Vector3d::Constant(1 / radius);
  const Eigen::SelfAdjointEigenSolver<Matrix6d> eig(scale.asDiagonal() * H * scale.asDiagonal());
  const Vector6d& ev = eig.eigenvalues();  // increasing
  Vector6d x = eig.eigenvectors().transpose() * scale.cwiseProduct(b);
  for (int i = 0; i < 6; ++i) x(i) = ev(i) > kDegenerateRatio * ev(5) ? x(i) / ev(i) : 0;
  const Vector6d centred = -scale.cwiseProduct(eig.eigenvectors() * x);
  step->head<3>() = centred.head<3>() - centred.tail<3>().cross(centre);  // rho = rho' - phi x c
  step->tail<3>() = centred.tail<3>();
  return eig.info() == Eigen::Success && step->allFinite();
}

// Fitness, RMSE and information of T over the finest level's correspondences. Information is the
// point-to-plane Gauss-Newton Hessian sum J^T J / sigma^2 for both methods (the photometric term has no
// calibrated noise; leaving it out is conservative), with sigma = max(voxel / 2, depth noise of both
// points): below half a voxel the downsampling, not the sensor, limits where a point is.
void Finish(const LevelCloud& target, const LevelCloud& source, const VoxelHash& grid, double max_distance,
            double voxel, int effective_points, const DepthNoise& noise, const Eigen::Isometry3d& T, IcpResult* result) {
  double sum_d2 = 0;
  size_t n = 0;
  Information6 info = Information6::Zero();
  for (const Eigen::Vector3d& q : source.points) {
    double d2 = 0;
    const int i = grid.Nearest(T * q, max_distance, &d2);
    if (i < 0) continue;
    const double sp = noise.Sigma(target.points[i].z()), sq = noise.Sigma(q.z());
    const double var = std::max(0.25 * voxel * voxel, sp * sp + sq * sq);
    const Vector6d J = Row(T.linear(), q, target.normals[i]);
    info.noalias() += J * J.transpose() / var;
    sum_d2 += d2;
    ++n;
  }
  result->fitness = static_cast<double>(n) / static_cast<double>(std::max<size_t>(1, source.points.size()));
  result->rmse = n ? std::sqrt(sum_d2 / static_cast<double>(n)) : 0;
  // Thousands of points do not make thousands of independent measurements: the sensor's depth
  // distortion is shared by all of them. The information is scaled to at most `effective_points`.
  const double scale = n > static_cast<size_t>(effective_points) ? effective_points / static_cast<double>(n) : 1.0;
  result->information = 0.5 * scale * (info + info.transpose());
}

// Why the clouds cannot be registered, or "" when they can.
std::string CheckClouds(const CloudFeatures& target, const CloudFeatures& source, bool coloured, size_t valid_target,
                        size_t valid_source) {
  if (target.size() == 0 || source.size() == 0)
    return fmt::format("empty cloud (target {} points, source {})", target.size(), source.size());
  if (target.normals.size() != target.size()) return "target cloud has no normal for every point";
  if (coloured && (target.intensity.size() != target.size() || target.colour_gradient.size() != target.size() ||
                   source.intensity.size() != source.size()))
    return "coloured ICP needs an intensity for every point and the target's colour_gradient";
  if (valid_target < kMinPoints || valid_source < kMinPoints)
    return fmt::format("too few valid (finite) points: target {}, source {}, need {}", valid_target, valid_source,
                       kMinPoints);
  return "";
}

}  // namespace

IcpResult AlignIcp(const CloudFeatures& target, const CloudFeatures& source, const Eigen::Isometry3d& init,
                   const IcpOptions& options) {
  options.Check();
  IcpResult result;
  result.T_target_source = init;
  const bool coloured = options.method == "coloured";
  const bool target_ok = target.normals.size() == target.size() &&
                         (!coloured || (target.intensity.size() == target.size() &&
                                        target.colour_gradient.size() == target.size()));
  const bool source_ok = !coloured || source.intensity.size() == source.size();
  const std::vector<int> valid_t = target_ok ? ValidPoints(target, true, coloured) : std::vector<int>();
  const std::vector<int> valid_s = source_ok ? ValidPoints(source, false, coloured) : std::vector<int>();
  result.reason = CheckClouds(target, source, coloured, valid_t.size(), valid_s.size());
  if (!result.reason.empty()) return result;
  if (!init.matrix().allFinite()) {
    result.reason = "initial transform is not finite";
    return result;
  }

  Eigen::Isometry3d T = init;
  for (size_t level = 0; level < options.voxel_levels.size(); ++level) {
    const double v = options.voxel_levels[level];
    const bool finest = level + 1 == options.voxel_levels.size();
    const double max_distance = options.max_correspondence_factor * v;
    const LevelCloud tgt = Downsample(target, valid_t, v);
    const LevelCloud src = Downsample(source, valid_s, v);
    const VoxelHash grid(tgt.points, max_distance);
    Eigen::Vector3d centre = Eigen::Vector3d::Zero();  // of the source points, and their RMS radius (m)
    for (const Eigen::Vector3d& q : src.points) centre += q;
    centre /= static_cast<double>(std::max<size_t>(1, src.points.size()));
    double radius = 0;
    for (const Eigen::Vector3d& q : src.points) radius += (q - centre).squaredNorm();
    radius = std::max(1e-2, std::sqrt(radius / static_cast<double>(std::max<size_t>(1, src.points.size()))));
    for (int it = 0; it < options.max_iterations; ++it) {
      Vector6d step;
      if (!GaussNewtonStep(tgt, src, grid, max_distance, coloured && finest, options.lambda_geometric,
                           options.depth_weighting ? &options.depth_noise : nullptr, centre, radius, T, &step))
        break;
      T = Retract(T, step);
      ++result.iterations;
      if (step.head<3>().norm() < options.convergence && step.tail<3>().norm() < options.convergence) break;
    }
    if (finest) Finish(tgt, src, grid, max_distance, v, options.effective_points, options.depth_noise, T, &result);
  }
  result.T_target_source = T;
  if (result.fitness < options.min_fitness) {
    result.reason = fmt::format("fitness {:.3f} < min_fitness {:.3f}", result.fitness, options.min_fitness);
  } else if (result.rmse > options.max_rmse) {
    result.reason = fmt::format("rmse {:.4f} m > max_rmse {:.4f} m", result.rmse, options.max_rmse);
  } else {
    result.ok = true;
  }
  return result;
}

AlignmentQuality EvaluateAlignment(const CloudFeatures& target, const CloudFeatures& source,
                                   const Eigen::Isometry3d& T_target_source, double max_distance) {
  AlignmentQuality quality;
  if (!(max_distance > 0 && std::isfinite(max_distance)) || !T_target_source.matrix().allFinite()) return quality;
  std::vector<Eigen::Vector3d> points;
  for (const Eigen::Vector3f& p : target.points)
    if (p.allFinite()) points.push_back(p.cast<double>());
  const VoxelHash grid(points, max_distance);
  size_t valid = 0;
  double sum_d2 = 0;
  for (const Eigen::Vector3f& q : source.points) {
    if (!q.allFinite()) continue;
    ++valid;
    double d2 = 0;
    if (grid.Nearest(T_target_source * q.cast<double>(), max_distance, &d2) < 0) continue;
    sum_d2 += d2;
    ++quality.correspondences;
  }
  if (valid) quality.fitness = static_cast<double>(quality.correspondences) / static_cast<double>(valid);
  if (quality.correspondences) quality.rmse = std::sqrt(sum_d2 / static_cast<double>(quality.correspondences));
  return quality;
}

}  // namespace recon
