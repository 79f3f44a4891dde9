#include "pipeline/report/svg_plots.h"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

#include "pipeline/report/html_util.h"

namespace recon::report {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr int kBins = 32;  // colour levels of an error-coloured trajectory

// Data coordinates -> pixels of a plot area.
struct Frame {
  double x0, x1, y0, y1;         // data range shown
  double left, top, w, h;        // plot area, px
  double X(double x) const { return left + (x - x0) / (x1 - x0) * w; }
  double Y(double y) const { return top + h - (y - y0) / (y1 - y0) * h; }
};

// Decimals that show ticks `step` apart without noise.
int TickDecimals(const std::vector<double>& ticks) {
  if (ticks.size() < 2) return 2;
  const double step = ticks[1] - ticks[0];
  return std::clamp(static_cast<int>(-std::floor(std::log10(step) + 1e-9)), 0, 6);
}

std::string SvgOpen(int width, int height, const std::string& title) {
  return fmt::format("<svg class=\"plot\" width=\"{0}\" height=\"{1}\" viewBox=\"0 0 {0} {1}\" role=\"img\">"
                     "<title>{2}</title><text class=\"plot-title\" x=\"8\" y=\"15\">{2}</text>\n",
                     width, height, Escape(title));
}

// Grid lines, tick labels and axis labels of a frame.
std::string Grid(const Frame& f, const std::string& x_label, const std::string& y_label) {
  std::string out = fmt::format(
      "<rect x=\"{:.1f}\" y=\"{:.1f}\" width=\"{:.1f}\" height=\"{:.1f}\" fill=\"#fff\" stroke=\"#999\"/>\n", f.left,
      f.top, f.w, f.h);
  const std::vector<double> xt = NiceTicks(f.x0, f.x1, 6), yt = NiceTicks(f.y0, f.y1, 5);
  const int xd = TickDecimals(xt), yd = TickDecimals(yt);
  for (double x : xt) {
    out += fmt::format("<line x1=\"{0:.1f}\" x2=\"{0:.1f}\" y1=\"{1:.1f}\" y2=\"{2:.1f}\" stroke=\"#e5e5e5\"/>"
                       "<text class=\"tick\" x=\"{0:.1f}\" y=\"{3:.1f}\" text-anchor=\"middle\">{4}</text>\n",
                       f.X(x), f.top, f.top + f.h, f.top + f.h + 13, Fixed(x, xd));
  }
  for (double y : yt) {
    out += fmt::format("<line x1=\"{0:.1f}\" x2=\"{1:.1f}\" y1=\"{2:.1f}\" y2=\"{2:.1f}\" stroke=\"#e5e5e5\"/>"
                       "<text class=\"tick\" x=\"{3:.1f}\" y=\"{4:.1f}\" text-anchor=\"end\">{5}</text>\n",
                       f.left, f.left + f.w, f.Y(y), f.left - 4, f.Y(y) + 4, Fixed(y, yd));
  }
  out += fmt::format("<text class=\"axis\" x=\"{:.1f}\" y=\"{:.1f}\" text-anchor=\"middle\">{}</text>\n",
                     f.left + f.w / 2, f.top + f.h + 30, Escape(x_label));
  out += fmt::format("<text class=\"axis\" transform=\"translate(12 {:.1f}) rotate(-90)\" text-anchor=\"middle\">{}"
                     "</text>\n",
                     f.top + f.h / 2, Escape(y_label));
  return out;
}

// A row of legend entries (a short line in the entry's style, then its label) starting at x.
std::string Legend(const std::vector<std::array<std::string, 3>>& entries, double x, double y) {
  std::string out;
  for (const auto& [label, colour, dash] : entries) {
    out += fmt::format("<line x1=\"{0:.1f}\" x2=\"{1:.1f}\" y1=\"{2:.1f}\" y2=\"{2:.1f}\" stroke=\"{3}\" "
                       "stroke-width=\"2.5\"{4}/><text class=\"legend\" x=\"{5:.1f}\" y=\"{6:.1f}\">{7}</text>\n",
                       x, x + 18, y, colour, dash.empty() ? "" : " stroke-dasharray=\"" + dash + "\"", x + 22, y + 4,
                       Escape(label));
    x += 34 + 6.5 * static_cast<double>(label.size());
  }
  return out;
}

std::string Polyline(const std::vector<std::pair<double, double>>& pts, const std::string& colour, double width,
                     bool dashed) {
  if (pts.size() < 2) return "";
  std::string out = "<polyline fill=\"none\" stroke-linejoin=\"round\" stroke-linecap=\"round\" points=\"";
  for (const auto& [x, y] : pts) out += fmt::format("{:.1f},{:.1f} ", x, y);
  out.pop_back();
  return out + fmt::format("\" stroke=\"{}\" stroke-width=\"{}\"{}/>\n", colour, width,
                           dashed ? " stroke-dasharray=\"5 3\"" : "");
}

struct Rgb {
  double r, g, b;
};

}  // namespace

std::vector<double> NiceTicks(double lo, double hi, int target) {
  std::vector<double> ticks;
  if (!(std::isfinite(lo) && std::isfinite(hi)) || hi <= lo || target < 1) return ticks;
  const double raw = (hi - lo) / target;
  const double mag = std::pow(10.0, std::floor(std::log10(raw)));
  double step = mag;
  for (double m : {1.0, 2.0, 5.0, 10.0}) {
    step = m * mag;
    if (step >= raw) break;
  }
  for (double v = std::ceil(lo / step - 1e-9) * step; v <= hi + 1e-9 * step; v += step)
    ticks.push_back(std::abs(v) < 1e-12 * step ? 0.0 : v);
  return ticks;
}

std::string ErrorColour(double e, double max) {
  // Plasma (Smith & van der Walt, matplotlib) sampled on [0, 0.9]: dark blue for small errors, orange
  // for large ones, every level readable on white (plasma's last tenth, pale yellow, is not).
  static constexpr std::array<Rgb, 5> kStops = {
      {{13, 8, 135}, {106, 0, 168}, {177, 42, 144}, {225, 100, 98}, {252, 166, 54}}};
  double u = max > 0 && std::isfinite(e) ? std::clamp(e / max, 0.0, 1.0) : 0.0;
  u *= static_cast<double>(kStops.size() - 1);
  const size_t k = std::min(static_cast<size_t>(u), kStops.size() - 2);
  const double a = u - static_cast<double>(k);
  auto mix = [&](double p, double q) { return static_cast<int>(std::lround(p + (q - p) * a)); };
  return fmt::format("#{:02x}{:02x}{:02x}", mix(kStops[k].r, kStops[k + 1].r), mix(kStops[k].g, kStops[k + 1].g),
                     mix(kStops[k].b, kStops[k + 1].b));
}

std::string LinePlot(const std::vector<Curve>& curves, const Axes& axes) {
  double x0 = kInf, x1 = -kInf, y0 = kInf, y1 = -kInf;
  for (const Curve& c : curves)
    for (size_t i = 0; i < c.x.size() && i < c.y.size(); ++i)
      if (std::isfinite(c.x[i]) && std::isfinite(c.y[i])) {
        x0 = std::min(x0, c.x[i]), x1 = std::max(x1, c.x[i]);
        y0 = std::min(y0, c.y[i]), y1 = std::max(y1, c.y[i]);
      }
  std::string out = SvgOpen(axes.width, axes.height, axes.title);
  const Frame empty{0, 1, 0, 1, 58, 42, axes.width - 74.0, axes.height - 82.0};
  if (x0 > x1) {
    out += Grid(empty, axes.x_label, axes.y_label);
    return out + fmt::format("<text class=\"legend\" x=\"{:.0f}\" y=\"{:.0f}\" text-anchor=\"middle\">no data</text>"
                             "</svg>\n",
                             empty.left + empty.w / 2, empty.top + empty.h / 2);
  }
  if (axes.y_from_zero) y0 = std::min(y0, 0.0), y1 = std::max(y1, 0.0);
  if (x1 - x0 < 1e-12) x0 -= 0.5, x1 += 0.5;
  if (y1 - y0 < 1e-12) y0 -= 0.5, y1 += 0.5;
  y1 += 0.05 * (y1 - y0);
  const Frame f{x0, x1, y0, y1, empty.left, empty.top, empty.w, empty.h};
  out += Grid(f, axes.x_label, axes.y_label);
  std::vector<std::array<std::string, 3>> legend;
  for (const Curve& c : curves) {
    std::vector<std::pair<double, double>> run;
    const size_t n = std::min(c.x.size(), c.y.size());
    for (size_t i = 0; i <= n; ++i) {  // i == n flushes the last run
      const bool ok = i < n && std::isfinite(c.x[i]) && std::isfinite(c.y[i]);
      if (ok) run.emplace_back(f.X(c.x[i]), f.Y(c.y[i]));
      if (!ok) {
        if (run.size() == 1)  // a lone point would not show as a polyline
          out += fmt::format("<circle cx=\"{:.1f}\" cy=\"{:.1f}\" r=\"2\" fill=\"{}\"/>\n", run[0].first,
                             run[0].second, c.colour);
        out += Polyline(run, c.colour, c.width, c.dashed);
        run.clear();
      }
    }
    legend.push_back({c.label, c.colour, c.dashed ? "5 3" : ""});
  }
  out += Legend(legend, f.left, 31);
  return out + "</svg>\n";
}

std::string BarChart(const std::vector<Bar>& bars, const std::string& title, const std::string& unit, int width) {
  constexpr double kRow = 22, kLabel = 120, kTop = 26;
  const int height = static_cast<int>(kTop + kRow * static_cast<double>(bars.size()) + 10);
  double vmax = 0;
  for (const Bar& b : bars) vmax = std::max(vmax, b.value);
  std::string out = SvgOpen(width, height, title);
  const double bar_w = width - kLabel - 170;
  for (size_t i = 0; i < bars.size(); ++i) {
    const Bar& b = bars[i];
    const double y = kTop + kRow * static_cast<double>(i);
    const double w = vmax > 0 && std::isfinite(b.value) ? std::max(0.0, b.value / vmax * bar_w) : 0.0;
    out += fmt::format("<text class=\"legend\" x=\"{:.0f}\" y=\"{:.1f}\" text-anchor=\"end\">{}</text>"
                       "<rect x=\"{:.0f}\" y=\"{:.1f}\" width=\"{:.1f}\" height=\"{:.0f}\" fill=\"{}\"><title>{}: {} {}"
                       "</title></rect><text class=\"legend\" x=\"{:.1f}\" y=\"{:.1f}\">{} {} {}</text>\n",
                       kLabel - 6, y + 14, Escape(b.label), kLabel, y + 3, w, kRow - 6, b.colour, Escape(b.label),
                       Fixed(b.value, 3), Escape(unit), kLabel + w + 5, y + 14, Fixed(b.value, 3), Escape(unit),
                       Escape(b.annotation));
  }
  return out + "</svg>\n";
}

std::string TrajectoryPlot(const std::vector<TrajectoryLayer>& layers, const std::vector<TrajectorySegment>& segments,
                           const TrajectoryPlotSpec& spec) {
  static constexpr const char* kAxisNames[] = {"x", "y", "z"};
  const int u = spec.axis_u, v = spec.axis_v;
  double u0 = kInf, u1 = -kInf, v0 = kInf, v1 = -kInf;
  auto extend = [&](const Eigen::Vector3d& p) {
    if (!p.allFinite()) return;
    u0 = std::min(u0, p[u]), u1 = std::max(u1, p[u]), v0 = std::min(v0, p[v]), v1 = std::max(v1, p[v]);
  };
  for (const TrajectoryLayer& l : layers)
    for (const Eigen::Vector3d& p : l.points) extend(p);
  for (const TrajectorySegment& s : segments) extend(s.a), extend(s.b);
  std::string out = SvgOpen(spec.width, spec.height, spec.title);
  const double right = spec.error_max > 0 ? 84.0 : 16.0;
  const double left = 58, top = 42, aw = spec.width - left - right, ah = spec.height - top - 42.0;
  if (u0 > u1) return out + "<text class=\"legend\" x=\"40\" y=\"60\">no poses</text></svg>\n";
  // Equal scale on both axes, the data centred, 5% margin, at least 10 cm shown.
  const double ru = std::max(u1 - u0, 0.1) * 1.1, rv = std::max(v1 - v0, 0.1) * 1.1;
  const double scale = std::min(aw / ru, ah / rv);
  const double cu = 0.5 * (u0 + u1), cv = 0.5 * (v0 + v1);
  const Frame f{cu - aw / 2 / scale, cu + aw / 2 / scale, cv - ah / 2 / scale, cv + ah / 2 / scale, left, top, aw, ah};
  out += Grid(f, std::string(kAxisNames[u]) + " (m)", std::string(kAxisNames[v]) + " (m)");
  auto px = [&](const Eigen::Vector3d& p) { return std::make_pair(f.X(p[u]), f.Y(p[v])); };

  std::vector<std::array<std::string, 3>> legend;
  for (const TrajectoryLayer& l : layers) {
    legend.push_back({l.label, l.error.empty() ? l.colour : ErrorColour(0.5 * spec.error_max, spec.error_max),
                      l.dashed ? "5 3" : ""});
    if (l.error.size() != l.points.size()) {
      std::vector<std::pair<double, double>> pts;
      for (const Eigen::Vector3d& p : l.points) pts.push_back(px(p));
      out += Polyline(pts, l.colour, l.width, l.dashed);
      continue;
    }
    // Error-coloured: consecutive segments of one colour level share a polyline.
    std::vector<std::pair<double, double>> run;
    std::string run_colour;
    for (size_t k = 0; k + 1 < l.points.size(); ++k) {
      const double a = l.error[k], b = l.error[k + 1];
      const double e = std::isfinite(a) && std::isfinite(b) ? 0.5 * (a + b) : std::isfinite(a) ? a : b;
      const double level =
          spec.error_max > 0 ? std::round(std::clamp(e / spec.error_max, 0.0, 1.0) * (kBins - 1)) / (kBins - 1) : 0;
      const std::string colour = std::isfinite(e) ? ErrorColour(level, 1.0) : l.colour;
      if (colour != run_colour && !run.empty()) {
        out += Polyline(run, run_colour, l.width, l.dashed);
        run = {run.back()};
      }
      if (run.empty()) run.push_back(px(l.points[k]));
      run.push_back(px(l.points[k + 1]));
      run_colour = colour;
    }
    out += Polyline(run, run_colour, l.width, l.dashed);
  }
  for (const TrajectorySegment& s : segments) {
    const auto [ax, ay] = px(s.a);
    const auto [bx, by] = px(s.b);
    out += fmt::format("<line x1=\"{:.1f}\" y1=\"{:.1f}\" x2=\"{:.1f}\" y2=\"{:.1f}\" stroke=\"{}\" stroke-width=\"1.2\" "
                       "stroke-opacity=\"0.8\"{}><title>{}</title></line>\n",
                       ax, ay, bx, by, s.colour, s.dashed ? " stroke-dasharray=\"3 3\"" : "", Escape(s.tooltip));
  }
  if (!segments.empty()) legend.push_back({"loop closure", segments.front().colour, ""});
  // Where the trajectories start.
  for (const TrajectoryLayer& l : layers)
    if (!l.points.empty() && l.error.size() == l.points.size()) {
      const auto [sx, sy] = px(l.points.front());
      out += fmt::format("<circle cx=\"{:.1f}\" cy=\"{:.1f}\" r=\"4\" fill=\"none\" stroke=\"#000\"><title>start"
                         "</title></circle>\n",
                         sx, sy);
    }
  out += Legend(legend, left, 31);
  if (spec.error_max > 0) {
    const std::string id = spec.id + "-cbar";
    const double bx = spec.width - right + 14;
    out += "<defs><linearGradient id=\"" + id + "\" x1=\"0\" y1=\"1\" x2=\"0\" y2=\"0\">";
    for (int k = 0; k <= 8; ++k)
      out += fmt::format("<stop offset=\"{:.3f}\" stop-color=\"{}\"/>", k / 8.0, ErrorColour(k / 8.0, 1.0));
    out += "</linearGradient></defs>\n";
    out += fmt::format("<rect x=\"{:.1f}\" y=\"{:.1f}\" width=\"12\" height=\"{:.1f}\" fill=\"url(#{})\" "
                       "stroke=\"#999\"/>\n",
                       bx, top, ah, id);
    const std::vector<double> ticks = NiceTicks(0, spec.error_max, 5);
    const int d = TickDecimals(ticks);
    for (double t : ticks) {
      const double y = top + ah - t / spec.error_max * ah;
      out += fmt::format("<text class=\"tick\" x=\"{:.1f}\" y=\"{:.1f}\">{}</text>\n", bx + 16, y + 4, Fixed(t, d));
    }
    out += fmt::format("<text class=\"axis\" transform=\"translate({:.1f} {:.1f}) rotate(-90)\" "
                       "text-anchor=\"middle\">ATE per pose (m)</text>\n",
                       bx + 60, top + ah / 2);
  }
  return out + "</svg>\n";
}

}  // namespace recon::report
