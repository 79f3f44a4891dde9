// Inline SVG charts of the report: line plots over time, horizontal bar charts and 2D projections
// of trajectories (equal scale on both axes, estimate coloured by its per-pose error). The SVG is
// written for embedding in HTML5 (no xmlns, no external references); text sizes come from the page CSS.
#pragma once

#include <Eigen/Core>

#include <string>
#include <vector>

namespace recon::report {

// One curve of a line plot.
struct Curve {
  std::string label;
  std::vector<double> x, y;  // same length; non-finite y values break the line
  std::string colour = "#1f77b4";
  double width = 1.5;   // stroke width, px
  bool dashed = false;  // dashed stroke (secondary curves)
};

// Frame of a line plot.
struct Axes {
  std::string title, x_label, y_label;
  int width = 370;   // px (three fit side by side)
  int height = 250;  // px
  bool y_from_zero = true;  // include 0 on the y axis (errors, counts)
};

// A line plot of `curves`; an empty plot (no finite point) says so in its frame.
std::string LinePlot(const std::vector<Curve>& curves, const Axes& axes);

// One bar of a bar chart.
struct Bar {
  std::string label;
  double value = 0;
  std::string colour = "#4c78a8";
  std::string annotation;  // printed after the value (e.g. "58 computed")
};

// Horizontal bars, one row each, scaled to the largest value; `unit` follows each value.
std::string BarChart(const std::vector<Bar>& bars, const std::string& title, const std::string& unit, int width = 580);

// A polyline of a trajectory plot.
struct TrajectoryLayer {
  std::string label;
  std::vector<Eigen::Vector3d> points;  // m
  std::string colour = "#333333";
  double width = 1.5;
  bool dashed = false;
  std::vector<double> error;  // per point, m: when non-empty, segments take ErrorColour (NaN: `colour`)
};

// A straight segment drawn over the trajectories (loop closures).
struct TrajectorySegment {
  Eigen::Vector3d a, b;
  std::string colour = "#d6336c";
  bool dashed = false;
  std::string tooltip;
};

// What a trajectory plot shows and how.
struct TrajectoryPlotSpec {
  std::string id;     // unique in the page (gradient ids derive from it)
  std::string title;
  int axis_u = 0;     // world axis along the plot's x (0 x, 1 y, 2 z)
  int axis_v = 1;     // world axis along the plot's y
  int width = 560;    // px (two fit side by side)
  int height = 460;   // px
  double error_max = 0;  // colour-bar maximum, m (0: no colour bar)
};

// The projection of `layers` (and `segments`) onto two world axes, equally scaled.
std::string TrajectoryPlot(const std::vector<TrajectoryLayer>& layers, const std::vector<TrajectorySegment>& segments,
                           const TrajectoryPlotSpec& spec);

// The colour of an error e in [0, max] on a viridis-like map, as "#rrggbb".
std::string ErrorColour(double e, double max);

// Up to about `target` round tick values (1, 2 or 5 × 10^k steps) covering [lo, hi].
std::vector<double> NiceTicks(double lo, double hi, int target);

}  // namespace recon::report
