#include "stages/ba/bundle_adjustment.h"

#include "stages/optimisation/relative_pose_error.h"

#include <ceres/ceres.h>
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <memory>
#include <numeric>

namespace recon {

Tracks BuildTracks(const std::vector<size_t>& feature_counts, const std::vector<KeyframeMatches>& matches) {
  std::vector<size_t> offset(feature_counts.size() + 1, 0);
  for (size_t k = 0; k < feature_counts.size(); ++k) offset[k + 1] = offset[k] + feature_counts[k];
  const size_t n = offset.back();
  std::vector<size_t> parent(n);
  std::iota(parent.begin(), parent.end(), 0);
  // The keyframes each root's track covers (sorted), to refuse a union that
  // would repeat one.
  std::vector<std::vector<int>> keyframes(n);
  for (size_t k = 0; k < feature_counts.size(); ++k)
    for (size_t f = offset[k]; f < offset[k + 1]; ++f) keyframes[f] = {static_cast<int>(k)};
  const auto find = [&](size_t x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  };
  Tracks out;
  std::vector<uint8_t> matched(n, 0);
  for (const KeyframeMatches& m : matches) {
    for (const auto& [fa, fb] : m.features) {
      const size_t x = offset[m.a] + fa, y = offset[m.b] + fb;
      size_t rx = find(x), ry = find(y);
      if (rx == ry) continue;
      std::vector<int> joined;
      std::set_union(keyframes[rx].begin(), keyframes[rx].end(), keyframes[ry].begin(), keyframes[ry].end(),
                     std::back_inserter(joined));
      if (joined.size() != keyframes[rx].size() + keyframes[ry].size()) {
        ++out.refused;
        continue;
      }
      if (rx > ry) std::swap(rx, ry);  // the lower id stays the root: deterministic
      parent[ry] = rx;
      keyframes[rx] = std::move(joined);
      keyframes[ry].clear();
      matched[x] = matched[y] = 1;
    }
  }
  std::map<size_t, size_t> track_of_root;
  for (size_t k = 0; k < feature_counts.size(); ++k) {
    for (size_t f = offset[k]; f < offset[k + 1]; ++f) {
      if (!matched[f]) continue;
      const size_t r = find(f);
      auto it = track_of_root.find(r);
      if (it == track_of_root.end()) {
        it = track_of_root.emplace(r, out.tracks.size()).first;
        out.tracks.emplace_back();
      }
      out.tracks[it->second].push_back({static_cast<int>(k), static_cast<int>(f - offset[k])});
    }
  }
  return out;
}

namespace {

// Pose blocks as the optimiser's: [x y z qx qy qz qw] for world_from_cam.
using PoseManifold = ceres::ProductManifold<ceres::EuclideanManifold<3>, ceres::EigenQuaternionManifold>;

struct Reprojection {
  Reprojection(const Intrinsics& K, const BaObservation& o, bool with_depth)
      : fx(K.fx),
        fy(K.fy),
        cx(K.cx),
        cy(K.cy),
        u(o.pixel.x()),
        v(o.pixel.y()),
        inv_sigma(1 / o.pixel_sigma),
        z(o.depth),
        inv_depth_sigma(with_depth ? 1 / o.depth_sigma : 0) {}

  template <typename T>
  bool operator()(const T* pose, const T* point, T* r) const {
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> t(pose);
    const Eigen::Map<const Eigen::Quaternion<T>> q(pose + 3);
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> X(point);
    const Eigen::Matrix<T, 3, 1> p = q.conjugate() * (X - t);  // camera frame
    if (p.z() <= T(1e-6)) {
      // Behind the camera: a large constant residual (no gradient) rather than
      // a division by ~0.
      r[0] = r[1] = T(1e3);
      if (inv_depth_sigma > 0) r[2] = T(1e3);
      return true;
    }
    r[0] = (T(fx) * p.x() / p.z() + T(cx) - T(u)) * T(inv_sigma);
    r[1] = (T(fy) * p.y() / p.z() + T(cy) - T(v)) * T(inv_sigma);
    if (inv_depth_sigma > 0) r[2] = (p.z() - T(z)) * T(inv_depth_sigma);
    return true;
  }

  double fx, fy, cx, cy, u, v, inv_sigma, z, inv_depth_sigma;
};

struct Blocks {
  std::vector<PoseBlock> poses;
  std::vector<std::array<double, 3>> points;
};

Blocks ToBlocks(const BaProblem& p) {
  Blocks b;
  for (const Eigen::Isometry3d& T : p.poses) b.poses.push_back(ToPoseBlock(T));
  for (const Eigen::Vector3d& X : p.landmarks) b.points.push_back({X.x(), X.y(), X.z()});
  return b;
}

void FromBlocks(const Blocks& b, BaProblem* p) {
  for (size_t k = 0; k < p->poses.size(); ++k) p->poses[k] = FromPoseBlock(b.poses[k]);
  for (size_t k = 0; k < p->landmarks.size(); ++k)
    p->landmarks[k] = Eigen::Vector3d(b.points[k][0], b.points[k][1], b.points[k][2]);
}

struct Rms {
  double px = 0, depth = 0;
};

Rms RmsOver(const BaProblem& p, const std::vector<size_t>& used) {
  double px = 0, depth = 0;
  size_t n_depth = 0;
  for (size_t k : used) {
    const BaObservation& o = p.observations[k];
    const Eigen::Vector3d c = p.poses[o.keyframe].inverse() * p.landmarks[o.landmark];
    if (c.z() <= 1e-6) continue;
    px += (p.K.Project(c) - o.pixel).squaredNorm();
    if (o.depth > 0) depth += (c.z() - o.depth) * (c.z() - o.depth), ++n_depth;
  }
  return {used.empty() ? 0 : std::sqrt(px / used.size()), n_depth == 0 ? 0 : std::sqrt(depth / n_depth)};
}

}  // namespace

double PoseEdgeChi2(const BaProblem& problem, const BaPoseEdge& edge, const Information6* information) {
  const RelativePoseError error(edge.T_a_b, information != nullptr ? *information : edge.information);
  const PoseBlock a = ToPoseBlock(problem.poses[edge.a]), b = ToPoseBlock(problem.poses[edge.b]);
  Eigen::Matrix<double, 6, 1> r;
  error(a.data(), b.data(), r.data());
  return r.squaredNorm();
}

double ObservationChi2(const BaProblem& problem, const BaObservation& o, bool depth, double* pixel_error) {
  const Eigen::Vector3d c = problem.poses[o.keyframe].inverse() * problem.landmarks[o.landmark];
  if (c.z() <= 1e-6) {
    if (pixel_error != nullptr) *pixel_error = 1e9;
    return 1e18;
  }
  const Eigen::Vector2d e = problem.K.Project(c) - o.pixel;
  if (pixel_error != nullptr) *pixel_error = e.norm();
  double chi2 = e.squaredNorm() / (o.pixel_sigma * o.pixel_sigma);
  if (depth && o.depth > 0) chi2 += (c.z() - o.depth) * (c.z() - o.depth) / (o.depth_sigma * o.depth_sigma);
  return chi2;
}

BaReport SolveBundle(const BaSolveOptions& options, const std::vector<uint8_t>& pose_free,
                     const std::vector<uint8_t>& landmark_active, BaProblem* problem) {
  BaReport report;
  BaProblem& p = *problem;
  if (p.inlier.size() != p.observations.size()) p.inlier.assign(p.observations.size(), 1);
  ceres::SparseLinearAlgebraLibraryType library = ceres::SUITE_SPARSE;
  if (!ceres::IsSparseLinearAlgebraLibraryTypeAvailable(library)) library = ceres::EIGEN_SPARSE;
  std::vector<uint8_t> active = landmark_active;
  const auto used_observations = [&]() {
    // Landmarks with fewer than two inlier observations carry no information on
    // the poses.
    std::vector<int> count(p.landmarks.size(), 0);
    for (size_t k = 0; k < p.observations.size(); ++k)
      if (p.inlier[k] && active[p.observations[k].landmark]) ++count[p.observations[k].landmark];
    std::vector<size_t> used;
    for (size_t k = 0; k < p.observations.size(); ++k)
      if (p.inlier[k] && active[p.observations[k].landmark] && count[p.observations[k].landmark] >= 2)
        used.push_back(k);
    return used;
  };
  const BaProblem input = p;
  ceres::Solver::Summary last;
  for (int round = 0; round < options.rounds; ++round) {
    const std::vector<size_t> used = used_observations();
    if (used.empty()) break;
    Blocks blocks = ToBlocks(p);
    ceres::Problem::Options po;
    po.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    po.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    ceres::Problem cp(po);
    PoseManifold manifold;
    ceres::HuberLoss loss2(std::sqrt(options.chi2_2)), loss3(std::sqrt(options.chi2_3));
    std::vector<uint8_t> pose_in(p.poses.size(), 0), point_in(p.landmarks.size(), 0);
    for (size_t k : used) {
      const BaObservation& o = p.observations[k];
      const bool with_depth = options.depth && o.depth > 0;
      ceres::CostFunction* cost =
          with_depth ? static_cast<ceres::CostFunction*>(
                           new ceres::AutoDiffCostFunction<Reprojection, 3, 7, 3>(new Reprojection(p.K, o, true)))
                     : new ceres::AutoDiffCostFunction<Reprojection, 2, 7, 3>(new Reprojection(p.K, o, false));
      cp.AddResidualBlock(cost, with_depth ? &loss3 : &loss2, blocks.poses[o.keyframe].data(),
                          blocks.points[o.landmark].data());
      pose_in[o.keyframe] = point_in[o.landmark] = 1;
    }
    for (const BaPoseEdge& e : p.edges) {
      if (!pose_free[e.a] && !pose_free[e.b]) continue;
      cp.AddResidualBlock(RelativePoseError::Create(e.T_a_b, e.information), nullptr, blocks.poses[e.a].data(),
                          blocks.poses[e.b].data());
      pose_in[e.a] = pose_in[e.b] = 1;
    }
    auto ordering = std::make_shared<ceres::ParameterBlockOrdering>();
    for (size_t k = 0; k < p.poses.size(); ++k) {
      if (!pose_in[k]) continue;
      cp.SetManifold(blocks.poses[k].data(), &manifold);
      if (!pose_free[k]) cp.SetParameterBlockConstant(blocks.poses[k].data());
      ordering->AddElementToGroup(blocks.poses[k].data(), 1);
    }
    for (size_t k = 0; k < p.landmarks.size(); ++k)
      if (point_in[k]) ordering->AddElementToGroup(blocks.points[k].data(),
                                                   0);  // eliminated first
    report.poses = 0;
    for (size_t k = 0; k < p.poses.size(); ++k) report.poses += pose_in[k] && pose_free[k];
    ceres::Solver::Options so;
    so.linear_solver_type = ceres::SPARSE_SCHUR;
    so.sparse_linear_algebra_library_type = library;
    so.linear_solver_ordering = ordering;
    so.max_num_iterations = options.max_iterations;
    so.num_threads = 1;
    so.logging_type = ceres::SILENT;
    ceres::Solve(so, &cp, &last);
    report.iterations += static_cast<int>(last.iterations.size());
    if (!last.IsSolutionUsable()) break;
    FromBlocks(blocks, &p);
    if (round + 1 == options.rounds) break;
    // The chi2 gate on the new state: the outliers leave the next solve.
    for (size_t k : used) {
      const BaObservation& o = p.observations[k];
      const bool with_depth = options.depth && o.depth > 0;
      if (ObservationChi2(p, o, with_depth) > (with_depth ? options.chi2_3 : options.chi2_2)) {
        p.inlier[k] = 0;
        ++report.outliers;
      }
    }
  }
  const std::vector<size_t> kept = used_observations();
  report.ok = last.IsSolutionUsable() && !kept.empty();
  if (!report.ok) {
    // Nothing usable: the input state stays (outlier marks included).
    const std::vector<uint8_t> marks = p.inlier;
    p = input;
    p.inlier = marks;
  }
  report.observations = kept.size();
  std::vector<uint8_t> seen(p.landmarks.size(), 0);
  for (size_t k : kept) seen[p.observations[k].landmark] = 1;
  report.landmarks = std::count(seen.begin(), seen.end(), 1);
  const Rms before = RmsOver(input, kept), after = RmsOver(p, kept);
  report.rms_before_px = before.px;
  report.rms_after_px = after.px;
  report.depth_rms_before_m = before.depth;
  report.depth_rms_after_m = after.depth;
  report.message =
      fmt::format("{}, {} iterations, SPARSE_SCHUR on {}", ceres::TerminationTypeToString(last.termination_type),
                  report.iterations, ceres::SparseLinearAlgebraLibraryTypeToString(library));
  return report;
}

}  // namespace recon
