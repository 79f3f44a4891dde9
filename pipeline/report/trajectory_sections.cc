// The trajectory and error-over-time sections of the report.
#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <utility>

#include "pipeline/report/html_sections.h"
#include "pipeline/report/html_util.h"
#include "pipeline/report/svg_plots.h"

namespace recon::report {
namespace {

constexpr const char* kGroundTruthColour = "#222222";
constexpr const char* kOdometryColour = "#f2a65a";  // light: the unoptimised trajectory
constexpr const char* kEstimateColour = "#1f5fbf";
constexpr const char* kLoopColour = "#17a34a";  // green: apart from the error colours

// The two world axes with the largest extent and the remaining one, largest first.
std::array<int, 3> AxesByExtent(const std::vector<Eigen::Vector3d>& points) {
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(INFINITY), hi = Eigen::Vector3d::Constant(-INFINITY);
  for (const Eigen::Vector3d& p : points)
    if (p.allFinite()) lo = lo.cwiseMin(p), hi = hi.cwiseMax(p);
  const Eigen::Vector3d extent = points.empty() ? Eigen::Vector3d(3, 2, 1) : Eigen::Vector3d(hi - lo);
  std::array<int, 3> axes = {0, 1, 2};
  std::stable_sort(axes.begin(), axes.end(), [&](int a, int b) { return extent[a] > extent[b]; });
  return axes;
}

// The loop closures as segments between the keyframes' optimised positions.
std::vector<TrajectorySegment> LoopSegments(const RunData& d) {
  std::vector<TrajectorySegment> out;
  if (!d.loops.is_object() || !d.loops.contains("loops") || d.estimate.t.empty()) return out;
  const auto weights = LoopWeights(d.pose_graph);
  for (const nlohmann::json& l : d.loops["loops"]) {
    if (!l.contains("t_i") || !l.contains("t_j")) continue;
    const int i = static_cast<int>(JsonNumber(l, "i", -1)), j = static_cast<int>(JsonNumber(l, "j", -1));
    TrajectorySegment s;
    s.a = d.estimate.position[d.estimate.Nearest(JsonNumber(l, "t_i"))];
    s.b = d.estimate.position[d.estimate.Nearest(JsonNumber(l, "t_j"))];
    s.colour = kLoopColour;
    const auto w = weights.find({i, j});
    s.dashed = w != weights.end() && w->second.Rejected();
    s.tooltip = fmt::format("loop {}–{}: {} inliers, BoW {}{}", i, j, JsonText(l, "inliers", "?"),
                            Fixed(JsonNumber(l, "bow_score", NAN), 3),
                            s.dashed ? " (rejected by the optimiser)" : "");
    out.push_back(s);
  }
  return out;
}

}  // namespace

std::string TrajectorySection(const RunData& d) {
  std::string out = "<section id=\"trajectory\"><h2>Trajectory</h2>\n";
  if (d.estimate.t.empty() && d.odometry.t.empty())
    return out + "<p class=\"note\">No trajectory in this run (trajectory.txt / odometry.txt).</p></section>\n";
  std::vector<TrajectoryLayer> layers;
  if (d.has_groundtruth) layers.push_back({"ground truth", d.groundtruth, kGroundTruthColour, 1.2, false, {}});
  if (!d.odometry.position.empty())
    layers.push_back({"odometry (unoptimised)", d.odometry.position, kOdometryColour, 1.6, true, {}});
  double error_max = 0;
  for (double e : d.estimate.error_m)
    if (std::isfinite(e)) error_max = std::max(error_max, e);
  TrajectoryLayer est{"optimised", d.estimate.position, kEstimateColour, 2.4, false, {}};
  if (error_max > 0) est.error = d.estimate.error_m;
  if (!est.points.empty()) layers.push_back(est);
  const std::vector<TrajectorySegment> loops = LoopSegments(d);

  const std::array<int, 3> axes = AxesByExtent(d.has_groundtruth ? d.groundtruth : d.estimate.position);
  static constexpr const char* kNames[] = {"x", "y", "z"};
  const std::vector<std::pair<int, int>> views = {{axes[0], axes[1]}, {axes[0], axes[2]}};
  out += "<div class=\"plots\">\n";
  for (size_t k = 0; k < views.size(); ++k) {
    TrajectoryPlotSpec spec;
    spec.id = fmt::format("traj{}", k);
    spec.axis_u = std::min(views[k].first, views[k].second);
    spec.axis_v = std::max(views[k].first, views[k].second);
    spec.title = fmt::format("{}–{} projection ({})", kNames[spec.axis_u], kNames[spec.axis_v],
                             k == 0 ? "the two largest extents" : "largest and smallest extent");
    spec.error_max = error_max;
    out += TrajectoryPlot(layers, loops, spec);
  }
  out += "</div>\n";
  if (d.has_groundtruth && d.estimate.aligned)
    out += fmt::format(
        "<p class=\"small\">In the ground-truth frame: the optimised trajectory is mapped with the evaluation's "
        "alignment (eval.json gt_from_est, scale {}), coloured by its per-pose ATE (max {} m); the odometry with its "
        "own alignment (its metrics in run.json). {} loop closure{} drawn between the two keyframes' optimised "
        "positions (dashed: rejected by the optimiser). Hover a loop for its details.</p>\n",
        Fixed(JsonNumber(d.eval, "scale", 1.0), 4), Fixed(error_max, 3), loops.size(), loops.size() == 1 ? "" : "s");
  else
    out += "<p class=\"note\">No ground truth: the trajectories are shown as estimated (the first camera's "
           "frame), not aligned.</p>\n";
  return out + "</section>\n";
}

std::string ErrorsSection(const RunData& d) {
  std::string out = "<section id=\"errors\"><h2>Errors over time</h2>\n";
  if (d.ate.t.empty() && d.ate_odometry.t.empty())
    return out + "<p class=\"note\">No ground truth, or no pose associates with it: no ATE / RPE over time."
                 "</p></section>\n";
  auto curves = [](const TimeSeries& opt, const TimeSeries& odo) {
    std::vector<Curve> c;
    if (!odo.t.empty()) c.push_back({"odometry", odo.t, odo.value, kOdometryColour, 1.4, true});
    if (!opt.t.empty()) c.push_back({"optimised", opt.t, opt.value, kEstimateColour, 1.6, false});
    return c;
  };
  const double delta = JsonNumber(d.run.value("metrics", nlohmann::json()), "rpe_delta_s", 1.0);
  out += "<div class=\"plots\">\n";
  out += LinePlot(curves(d.ate, d.ate_odometry), {"ATE per pose", "time since the first pose (s)", "ATE (m)"});
  out += LinePlot(curves(d.rpe_trans, d.rpe_trans_odometry),
                  {fmt::format("RPE, translation (Δ = {} s)", Fixed(delta, 2)), "time of the pair's first pose (s)",
                   "RPE (m)"});
  out += LinePlot(curves(d.rpe_rot, d.rpe_rot_odometry),
                  {fmt::format("RPE, rotation (Δ = {} s)", Fixed(delta, 2)), "time of the pair's first pose (s)",
                   "RPE (deg)"});
  out += "</div>\n";
  if (d.rpe_trans.t.empty())
    out += fmt::format("<p class=\"note\">No pose pair is Δ = {} s apart: no RPE.</p>\n", Fixed(delta, 2));
  return out + "</section>\n";
}

}  // namespace recon::report
