// The registration and loop-closure sections of the report (edges.json, loops.json, pose_graph.json).
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <tuple>

#include "pipeline/report/html_sections.h"
#include "pipeline/report/html_util.h"
#include "pipeline/report/svg_plots.h"

namespace recon::report {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr size_t kMaxRows = 300;  // longer lists are cut (the JSON files have everything)

// What the report shows of one registration edge.
struct EdgeRow {
  double t = kNaN;  // t_i - t0, s
  int i = -1, j = -1;
  std::string type, method, reason, path;
  bool ok = false;
  double matches = kNaN, correspondences = kNaN, inliers_2d = kNaN;  // ORB matching and RANSAC
  double inliers_3d = kNaN, rmse = kNaN;                                 // ICP
  bool sub_failed = false;  // ok, but one of its 2D / 3D attempts failed
};

// The 2D or 3D attempt of an edge: diagnostics[kind] for combined edges, the edge itself when its method is kind.
const nlohmann::json* Attempt(const nlohmann::json& e, const char* kind) {
  if (e.contains("diagnostics") && e["diagnostics"].is_object() && e["diagnostics"].contains(kind) &&
      e["diagnostics"][kind].is_object())
    return &e["diagnostics"][kind];
  return JsonText(e, "method") == kind ? &e : nullptr;
}

EdgeRow ParseEdge(const nlohmann::json& e, double t0) {
  EdgeRow r;
  r.t = JsonNumber(e, "t_i", kNaN) - t0;
  r.i = static_cast<int>(JsonNumber(e, "i", -1));
  r.j = static_cast<int>(JsonNumber(e, "j", -1));
  r.type = JsonText(e, "type", "?");
  r.method = JsonText(e, "method", "?");
  r.ok = e.value("ok", false);
  r.reason = JsonText(e, "reason");
  r.rmse = JsonNumber(e, "rmse", kNaN);
  if (e.contains("diagnostics") && e["diagnostics"].is_object()) r.path = JsonText(e["diagnostics"], "path");
  if (const nlohmann::json* a = Attempt(e, "2d")) {
    const nlohmann::json diag = a->value("diagnostics", nlohmann::json::object());
    r.matches = JsonNumber(diag, "matches", kNaN);
    r.correspondences = JsonNumber(diag, "correspondences", kNaN);
    r.inliers_2d = JsonNumber(*a, "inliers", kNaN);
    if (a != &e && !a->value("ok", true)) r.sub_failed = true;
  }
  if (const nlohmann::json* a = Attempt(e, "3d")) {
    r.inliers_3d = JsonNumber(*a, "inliers", kNaN);
    if (a != &e && !a->value("ok", true)) r.sub_failed = true;
  }
  return r;
}

std::string Count(double v) { return std::isfinite(v) ? fmt::format("{:.0f}", v) : "–"; }

// A candidate's verdict with its rule or its reason ("accepted (strict_3d)", "rejected: ..."); runs
// before the acceptance rules wrote the whole verdict as one text.
std::string VerdictText(const nlohmann::json& c) {
  const std::string verdict = JsonText(c, "verdict");
  if (c.contains("rule")) return verdict + " (" + JsonText(c, "rule") + ")";
  if (c.contains("reason")) return verdict + ": " + JsonText(c, "reason");
  return verdict;
}

}  // namespace

std::map<std::pair<int, int>, LoopWeight> LoopWeights(const nlohmann::json& graph) {
  std::map<std::pair<int, int>, LoopWeight> out;
  if (!graph.is_object() || !graph.contains("edges") || !graph["edges"].is_array()) return out;
  const nlohmann::json summary = graph.value("summary", nlohmann::json::object());
  const nlohmann::json weights = summary.value("edge_weights", nlohmann::json::array());
  const nlohmann::json pruned = summary.value("pruned_edges", nlohmann::json::array());
  const nlohmann::json& edges = graph["edges"];
  for (size_t k = 0; k < edges.size(); ++k) {
    if (JsonText(edges[k], "type") != "loop") continue;
    LoopWeight w;
    if (k < weights.size() && weights[k].is_number()) w.weight = weights[k].get<double>();
    for (const auto& p : pruned) w.pruned = w.pruned || (p.is_number() && p.get<size_t>() == k);
    out[{static_cast<int>(JsonNumber(edges[k], "i", -1)), static_cast<int>(JsonNumber(edges[k], "j", -1))}] = w;
  }
  return out;
}

std::string RegistrationSection(const RunData& d) {
  std::string out = "<section id=\"registration\"><h2>Registration</h2>\n";
  if (!d.edges.is_array()) return out + "<p class=\"note\">No edges.json in this run.</p></section>\n";
  std::vector<EdgeRow> rows;
  for (const nlohmann::json& e : d.edges) rows.push_back(ParseEdge(e, d.t0));

  std::map<std::tuple<std::string, std::string, bool>, int> counts;
  for (const EdgeRow& r : rows) ++counts[{r.type, r.method, r.ok}];
  out += "<table class=\"num\">\n" + Row({"type", "method", "status", "edges"}, true);
  for (const auto& [key, n] : counts)
    out += Row({Escape(std::get<0>(key)), Escape(std::get<1>(key)), std::get<2>(key) ? "ok" : "<b>failed</b>",
                std::to_string(n)});
  out += fmt::format("<tr class=\"total\"><td>all</td><td></td><td></td><td>{}</td></tr>\n</table>\n", rows.size());

  Curve matches{"ORB matches", {}, {}, "#9ecae1", 1.3, false};
  Curve correspondences{"correspondences", {}, {}, "#6baed6", 1.3, true};
  Curve inliers{"RANSAC inliers", {}, {}, "#08519c", 1.6, false};
  Curve icp{"ICP inliers", {}, {}, "#2ca02c", 1.6, false};
  for (const EdgeRow& r : rows) {
    matches.x.push_back(r.t), matches.y.push_back(r.matches);
    correspondences.x.push_back(r.t), correspondences.y.push_back(r.correspondences);
    inliers.x.push_back(r.t), inliers.y.push_back(r.inliers_2d);
    icp.x.push_back(r.t), icp.y.push_back(r.inliers_3d);
  }
  out += "<div class=\"plots\">\n";
  out += LinePlot({matches, correspondences, inliers},
                  {"2D: matches and inliers per pair", "time of the pair's first frame (s)", "count", 560});
  out += LinePlot({icp}, {"3D: ICP inliers per pair", "time of the pair's first frame (s)", "points", 560});
  out += "</div>\n";

  std::vector<const EdgeRow*> failed, partial;
  for (const EdgeRow& r : rows) {
    if (!r.ok || r.type == "broken") failed.push_back(&r);
    else if (r.sub_failed) partial.push_back(&r);
  }
  out += fmt::format("<h3>Failed and broken edges ({})</h3>\n", failed.size());
  if (failed.empty()) {
    out += "<p class=\"good\">None: every pair registered.</p>\n";
  } else {
    out += "<table class=\"num\">\n" + Row({"i", "j", "t (s)", "type", "method", "reason"}, true);
    for (size_t k = 0; k < failed.size() && k < kMaxRows; ++k) {
      const EdgeRow& r = *failed[k];
      out += fmt::format("<tr class=\"bad\"><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td>"
                         "<td class=\"text\">{}</td></tr>\n",
                         r.i, r.j, Fixed(r.t, 2), Escape(r.type), Escape(r.method), Escape(r.reason));
    }
    out += "</table>\n";
  }
  if (!partial.empty()) {
    out += fmt::format("<details><summary>{} edge{} registered after one of the 2D / 3D attempts failed"
                       "</summary>\n<table class=\"num\">\n",
                       partial.size(), partial.size() == 1 ? "" : "s");
    out += Row({"i", "j", "t (s)", "method", "matches", "2D inliers", "3D inliers", "path"}, true);
    for (size_t k = 0; k < partial.size() && k < kMaxRows; ++k) {
      const EdgeRow& r = *partial[k];
      out += Row({std::to_string(r.i), std::to_string(r.j), Fixed(r.t, 2), Escape(r.method), Count(r.matches),
                  Count(r.inliers_2d), Count(r.inliers_3d), "<span class=\"text\">" + Escape(r.path) + "</span>"});
    }
    out += "</table></details>\n";
  }
  return out + "</section>\n";
}

std::string LoopsSection(const RunData& d) {
  std::string out = "<section id=\"loops\"><h2>Loop closures</h2>\n";
  if (!d.loops.is_object()) return out + "<p class=\"note\">No loops.json in this run.</p></section>\n";
  const nlohmann::json loops = d.loops.value("loops", nlohmann::json::array());
  const nlohmann::json candidates = d.loops.value("candidates", nlohmann::json::array());
  const size_t keyframes = d.loops.value("keyframes", nlohmann::json::array()).size();
  size_t accepted = 0;
  for (const nlohmann::json& c : candidates) accepted += c.value("accepted", false) ? 1 : 0;
  const auto weights = LoopWeights(d.pose_graph);
  size_t rejected_by_graph = 0;
  for (const nlohmann::json& l : loops) {
    const auto w = weights.find({static_cast<int>(JsonNumber(l, "i", -1)), static_cast<int>(JsonNumber(l, "j", -1))});
    rejected_by_graph += w != weights.end() && w->second.Rejected() ? 1 : 0;
  }
  out += fmt::format("<p>{} keyframes; {} candidate pairs checked, {} accepted; <b>{} loop closure{}</b> in the "
                     "pose graph, {} of them rejected by the optimiser (robust loss / pruning).</p>\n",
                     keyframes, candidates.size(), accepted, loops.size(), loops.size() == 1 ? "" : "s",
                     rejected_by_graph);
  if (!loops.empty()) {
    out += "<table class=\"num\">\n" +
           Row({"#", "i", "j", "t_j − t_i (s)", "sources", "BoW score", "inliers", "RMSE", "method", "graph weight"},
               true);
    for (size_t k = 0; k < loops.size() && k < kMaxRows; ++k) {
      const nlohmann::json& l = loops[k];
      const int i = static_cast<int>(JsonNumber(l, "i", -1)), j = static_cast<int>(JsonNumber(l, "j", -1));
      const auto w = weights.find({i, j});
      const std::string weight = w == weights.end() ? "–"
                                 : w->second.pruned ? "pruned"
                                                    : Fixed(w->second.weight, 3);
      out += fmt::format("<tr{}>", w != weights.end() && w->second.Rejected() ? " class=\"bad\"" : "");
      for (const std::string& c :
           {std::to_string(k + 1), std::to_string(i), std::to_string(j),
            Fixed(JsonNumber(l, "t_j", kNaN) - JsonNumber(l, "t_i", kNaN), 2), Escape(JsonText(l, "sources", "–")),
            Fixed(JsonNumber(l, "bow_score", kNaN), 4), Escape(JsonText(l, "inliers", "–")),
            Fixed(JsonNumber(l, "rmse", kNaN), 4), Escape(JsonText(l, "method", "–")), weight})
        out += "<td>" + c + "</td>";
      out += "</tr>\n";
    }
    out += "</table>\n";
  }
  if (!candidates.empty()) {
    out += fmt::format("<details><summary>All {} candidates and their verdicts</summary>\n<table class=\"num\">\n",
                       candidates.size());
    out += Row({"i", "j", "sources", "BoW score", "inliers", "verdict"}, true);
    for (size_t k = 0; k < candidates.size() && k < kMaxRows; ++k) {
      const nlohmann::json& c = candidates[k];
      out += fmt::format("<tr{}><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td class=\"text\">{}</td>"
                         "</tr>\n",
                         c.value("accepted", false) ? " class=\"goodrow\"" : "", Escape(JsonText(c, "i", "?")),
                         Escape(JsonText(c, "j", "?")), Escape(JsonText(c, "sources", "–")),
                         Fixed(JsonNumber(c, "bow_score", kNaN), 4), Escape(JsonText(c, "inliers", "–")),
                         Escape(VerdictText(c)));
    }
    if (candidates.size() > kMaxRows)
      out += fmt::format("<tr><td colspan=\"6\">… {} more in loops.json</td></tr>\n", candidates.size() - kMaxRows);
    out += "</table></details>\n";
  }
  return out + "</section>\n";
}

}  // namespace recon::report
