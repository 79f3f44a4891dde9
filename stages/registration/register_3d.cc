#include "stages/registration/register_3d.h"

#include <fmt/format.h>

#include <chrono>

namespace recon {
namespace {

double MsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

constexpr size_t kMinCloudPoints = 10;

}  // namespace

nlohmann::json EdgeSummary(const Edge& e) {
  nlohmann::json info = nlohmann::json::array();
  for (int r = 0; r < 6; ++r)
    for (int c = 0; c < 6; ++c) info.push_back(e.information(r, c));
  return {{"ok", e.ok},         {"reason", e.reason}, {"method", e.method},          {"T_i_j", IsometryToJson(e.T_i_j)},
          {"information", info}, {"inliers", e.inliers}, {"rmse", e.rmse}, {"diagnostics", e.diagnostics}};
}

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

Edge FuseEstimates(const Edge& a, const Edge& b) {
  const Eigen::Isometry3d d = a.T_i_j.inverse() * b.T_i_j;
  Eigen::Matrix<double, 6, 1> delta;
  const Eigen::AngleAxisd aa(d.linear());
  delta << d.translation(), aa.angle() * aa.axis();  // first-order Log, enough for agreeing estimates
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
  if (e2d.ok && e3d.ok) {
    const Eigen::Isometry3d diff = e2d.T_i_j.inverse() * e3d.T_i_j;
    const double dt = TranslationM(diff), dr = RotationDeg(diff);
    if (dt <= options.agree_translation && dr <= options.agree_rotation_deg) {
      out = options.fuse ? FuseEstimates(e2d, e3d) : e3d;
      out.method = "combined";
      path = fmt::format("2d and 3d agree ({:.3f} m, {:.2f} deg): 3d refined from the 2d guess{}", dt, dr,
                         options.fuse ? ", fused by information" : "");
    } else {
      // Judge both transforms on the same geometry: the better-aligned clouds win.
      const double max_distance = 2.0 * std::max(ci.voxel_size, cj.voxel_size);
      const AlignmentQuality q2 = EvaluateAlignment(ci, cj, e2d.T_i_j, max_distance);
      const AlignmentQuality q3 = EvaluateAlignment(ci, cj, e3d.T_i_j, max_distance);
      const bool pick3 = q3.fitness > q2.fitness || (q3.fitness == q2.fitness && q3.rmse <= q2.rmse);
      out = pick3 ? e3d : e2d;
      path = fmt::format("2d and 3d disagree ({:.3f} m, {:.2f} deg): chose {} (cloud fitness 2d {:.3f}, 3d {:.3f}; "
                         "rmse 2d {:.4f}, 3d {:.4f})",
                         dt, dr, pick3 ? "3d" : "2d", q2.fitness, q3.fitness, q2.rmse, q3.rmse);
    }
  } else if (e2d.ok) {
    out = e2d;
    path = "3d failed (" + e3d.reason + "): took 2d";
  } else if (e3d.ok) {
    out = e3d;
    path = "2d failed (" + e2d.reason + "): took 3d";
  } else {
    out = e2d;
    out.method = "combined";
    out.reason = "2d: " + e2d.reason + "; 3d: " + e3d.reason;
    path = "both failed";
  }
  out.diagnostics = {{"path", path}, {"2d", EdgeSummary(e2d)}, {"3d", EdgeSummary(e3d)}};
  return out;
}

}  // namespace recon
