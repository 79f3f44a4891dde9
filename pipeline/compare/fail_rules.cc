#include "pipeline/compare/fail_rules.h"

#include <fmt/format.h>

#include <cctype>
#include <cmath>

#include "pipeline/core/error.h"
#include "pipeline/core/text.h"

namespace recon {
namespace {

std::optional<double> StageValue(const Comparison& c, const std::string& stage, const std::string& key) {
  const StageComparison* s = c.Stage(stage);
  if (s == nullptr || !s->values.contains(key) || !s->values[key].is_number()) return std::nullopt;
  return s->values[key].get<double>();
}

std::optional<double> RunAte(const RunInfo& r, const char* section) {
  const nlohmann::json& m = r.manifest;
  if (!m.contains(section) || !m[section].is_object() || !m[section].contains("ate_m")) return std::nullopt;
  const nlohmann::json& ate = m[section]["ate_m"];
  if (!ate.is_object() || !ate.contains("rmse") || !ate["rmse"].is_number()) return std::nullopt;
  return ate["rmse"].get<double>();
}

std::optional<MetricValue> Of(std::optional<double> v) {
  if (!v) return std::nullopt;
  return MetricValue{*v, 0.0};
}
// B - A, with A as the reference of "%".
std::optional<MetricValue> Increase(std::optional<double> a, std::optional<double> b) {
  if (!a || !b) return std::nullopt;
  return MetricValue{*b - *a, *a};
}
// A - B, with A as the reference of "%".
std::optional<MetricValue> Drop(std::optional<double> a, std::optional<double> b) {
  if (!a || !b) return std::nullopt;
  return MetricValue{*a - *b, *a};
}

std::pair<std::optional<double>, std::optional<double>> Seconds(const Comparison& c, const std::string& stage) {
  if (stage.empty()) return {c.a.manifest.value("seconds", 0.0), c.b.manifest.value("seconds", 0.0)};
  const StageComparison* s = c.Stage(stage);
  if (s == nullptr) return {std::nullopt, std::nullopt};
  return {s->seconds_a, s->seconds_b};
}

std::string Trim(const std::string& s) {
  size_t b = 0, e = s.size();
  while (b < e && std::isspace(static_cast<unsigned char>(s[b]))) ++b;
  while (e > b && std::isspace(static_cast<unsigned char>(s[e - 1]))) --e;
  return s.substr(b, e - b);
}

bool IsName(const std::string& s) {
  if (s.empty()) return false;
  for (char ch : s)
    if (!std::islower(static_cast<unsigned char>(ch)) && !std::isdigit(static_cast<unsigned char>(ch)) && ch != '_')
      return false;
  return true;
}

const char* OpText(RuleOp op) {
  switch (op) {
    case RuleOp::kGreater:
      return ">";
    case RuleOp::kGreaterEqual:
      return ">=";
    case RuleOp::kLess:
      return "<";
    case RuleOp::kLessEqual:
      return "<=";
    case RuleOp::kEqual:
      return "=";
    case RuleOp::kNotEqual:
      return "!=";
  }
  return "?";
}

bool Holds(double v, RuleOp op, double t) {
  switch (op) {
    case RuleOp::kGreater:
      return v > t;
    case RuleOp::kGreaterEqual:
      return v >= t;
    case RuleOp::kLess:
      return v < t;
    case RuleOp::kLessEqual:
      return v <= t;
    case RuleOp::kEqual:
      return v == t;
    case RuleOp::kNotEqual:
      return v != t;
  }
  return false;
}

FailRule ParseRule(const std::string& raw, const std::vector<FailMetric>& metrics) {
  FailRule r;
  r.text = Trim(raw);
  auto fail = [&](const std::string& why) { return UsageError(fmt::format("--fail-on '{}': {}", r.text, why)); };
  if (r.text.empty()) throw fail("empty rule (expected METRIC OP VALUE, e.g. ate_increase>10%)");
  const size_t op_pos = r.text.find_first_of("<>=!");
  if (op_pos == std::string::npos) throw fail("no operator (expected one of > >= < <= = == !=)");
  std::string lhs = Trim(r.text.substr(0, op_pos));
  std::string rest = r.text.substr(op_pos);
  struct OpToken {
    const char* text;
    RuleOp op;
  };
  const OpToken ops[] = {{">=", RuleOp::kGreaterEqual}, {"<=", RuleOp::kLessEqual}, {"==", RuleOp::kEqual},
                         {"!=", RuleOp::kNotEqual},     {">", RuleOp::kGreater},    {"<", RuleOp::kLess},
                         {"=", RuleOp::kEqual}};
  size_t op_len = 0;
  for (const OpToken& t : ops)
    if (rest.rfind(t.text, 0) == 0) {
      r.op = t.op;
      op_len = std::char_traits<char>::length(t.text);
      break;
    }
  if (op_len == 0) throw fail("unknown operator (expected one of > >= < <= = == !=)");
  const std::string value = Trim(rest.substr(op_len));
  if (value.empty()) throw fail(fmt::format("no value after '{}'", OpText(r.op)));
  if (value.find_first_of("<>=!") != std::string::npos) throw fail("more than one operator");

  if (!lhs.empty() && lhs.back() == '?') {
    r.optional = true;
    lhs = Trim(lhs.substr(0, lhs.size() - 1));
  }
  const size_t dot = lhs.find('.');
  r.metric = lhs.substr(0, dot);
  if (dot != std::string::npos) r.qualifier = lhs.substr(dot + 1);
  const FailMetric* m = nullptr;
  for (const FailMetric& candidate : metrics)
    if (candidate.name == r.metric) m = &candidate;
  if (m == nullptr) {
    std::string names;
    for (const FailMetric& candidate : metrics) names += (names.empty() ? "" : ", ") + candidate.name;
    throw fail(fmt::format("unknown metric '{}' (known: {})", r.metric, names));
  }
  if (dot != std::string::npos && (!m->takes_stage || !IsName(r.qualifier)))
    throw fail(m->takes_stage ? "expected a stage name after '.'"
                              : fmt::format("metric '{}' takes no '.STAGE'", r.metric));
  if (m->stage_valued) {
    if (r.op != RuleOp::kEqual && r.op != RuleOp::kNotEqual) throw fail("only = and != apply to a stage name");
    if (!IsName(value)) throw fail("expected a stage name (or 'any') as the value");
    r.name = value;
    return r;
  }
  std::string number = value;
  if (!number.empty() && number.back() == '%') {
    r.percent = true;
    number = Trim(number.substr(0, number.size() - 1));
    if (m->percent == PercentMeaning::kNotAllowed)
      throw fail(fmt::format("metric '{}' takes no '%' (give the value in its unit)", r.metric));
  }
  if (!ParseDouble(number, &r.value)) {
    const char* with = m->percent == PercentMeaning::kNotAllowed ? "" : " (optionally with %)";
    throw fail(fmt::format("expected a number{} as the value, got '{}'", with, value));
  }
  return r;
}

// Why a run cannot be judged: it failed (in which stage, with what error), or "" when it did not.
std::string FailureOf(const RunInfo& r, const char* which) {
  const nlohmann::json& m = r.manifest;
  if (m.value("status", "") != "failed") return "";
  const nlohmann::json error = m.value("error", nlohmann::json::object());
  const std::string stage = error.value("stage", "");
  return fmt::format("run {} failed{}: {}", which, stage.empty() ? "" : " in " + stage, error.value("message", "?"));
}

// Why the comparison lacks a metric, for the message.
std::string MissingReason(const Comparison& c, const std::string& metric) {
  for (const std::string& f : {FailureOf(c.b, "B"), FailureOf(c.a, "A")})
    if (!f.empty()) return f;
  const std::string until = c.b.manifest.value("until", "");
  return fmt::format("the comparison has no {}{}", metric,
                     until.empty() ? " (no ground truth, or no export files)" : " (run B stopped after " + until + ")");
}

}  // namespace

bool FailsGate(const RuleOutcome& outcome) { return outcome.fired || outcome.missing; }

std::vector<FailMetric> FailMetrics() {
  using P = PercentMeaning;
  const auto ate = [](const char* section) {
    return [section](const Comparison& c, const std::string&) { return Of(RunAte(c.b, section)); };
  };
  const auto increase = [](const char* section) {
    return [section](const Comparison& c, const std::string&) {
      return Increase(RunAte(c.a, section), RunAte(c.b, section));
    };
  };
  const auto b_value = [](const char* stage, const char* key) {
    return [stage, key](const Comparison& c, const std::string&) { return Of(StageValue(c, stage, key)); };
  };
  const auto drop = [](const char* stage, const char* key_a, const char* key_b) {
    return [=](const Comparison& c, const std::string&) {
      return Drop(StageValue(c, stage, key_a), StageValue(c, stage, key_b));
    };
  };
  return {
      {"ate", "B's ATE RMSE against ground truth, m (optimised trajectory)", P::kNotAllowed, false, false,
       ate("metrics")},
      {"ate_increase", "B's ATE RMSE minus A's, m; % of A's", P::kShareOfA, false, false, increase("metrics")},
      {"ate_odometry", "B's odometry-only ATE RMSE, m", P::kNotAllowed, false, false, ate("metrics_odometry")},
      {"ate_odometry_increase", "B's odometry-only ATE RMSE minus A's, m; % of A's", P::kShareOfA, false, false,
       increase("metrics_odometry")},
      {"ate_vs_a", "RMSE of B's trajectory against A's (SE3-aligned), m", P::kNotAllowed, false, false,
       b_value("optimisation", "ate_b_vs_a")},
      {"success_rate", "B's registration success rate, 0..1 (% = fraction)", P::kFraction, false, false,
       b_value("registration", "success_rate_b")},
      {"success_rate_drop", "A's success rate minus B's, 0..1 (% = percentage points)", P::kFraction, false, false,
       [](const Comparison& c, const std::string&) {
         const auto v =
             Drop(StageValue(c, "registration", "success_rate_a"), StageValue(c, "registration", "success_rate_b"));
         return v ? std::optional<MetricValue>(MetricValue{v->value, 0.0}) : std::nullopt;
       }},
      {"inliers_drop", "A's mean registration inliers minus B's; % of A's", P::kShareOfA, false, false,
       drop("registration", "mean_inliers_a", "mean_inliers_b")},
      {"broken", "B's broken odometry edges", P::kNotAllowed, false, false, b_value("registration", "broken_b")},
      {"pose_diff_translation", "max translation difference of the same pairs' T_i_j, m", P::kNotAllowed, false, false,
       b_value("registration", "pose_diff_translation_max_m")},
      {"pose_diff_rotation", "max rotation difference of the same pairs' T_i_j, deg", P::kNotAllowed, false, false,
       b_value("registration", "pose_diff_rotation_max_deg")},
      {"loops", "B's accepted loops", P::kNotAllowed, false, false, b_value("loop_closure", "loops_b")},
      {"loops_lost", "loops in A but not in B; % of A's loops", P::kShareOfA, false, false,
       [](const Comparison& c, const std::string&) {
         const auto lost = StageValue(c, "loop_closure", "loops_only_a"), a = StageValue(c, "loop_closure", "loops_a");
         return lost && a ? std::optional<MetricValue>(MetricValue{*lost, *a}) : std::nullopt;
       }},
      {"depth_changed", "fraction of valid depth pixels changed by depth_filter, 0..1 (% = fraction)", P::kFraction,
       false, false, b_value("depth_filter", "changed_fraction")},
      {"chamfer", "mean of both directions' mean mesh-vertex distances, m", P::kNotAllowed, false, false,
       b_value("export", "chamfer_mean_m")},
      {"chamfer_p95", "larger of both directions' 95th-percentile vertex distances, m", P::kNotAllowed, false, false,
       b_value("export", "chamfer_p95_m")},
      {"octomap_iou", "occupied-voxel IoU of the OctoMaps, 0..1 (% = fraction)", P::kFraction, false, false,
       b_value("export", "octomap_iou")},
      {"time_ratio", "B's wall time over A's, whole run or .STAGE (% = fraction: 150% = 1.5)", P::kFraction, true,
       false,
       [](const Comparison& c, const std::string& stage) -> std::optional<MetricValue> {
         const auto [a, b] = Seconds(c, stage);
         if (!a || !b || *a <= 0) return std::nullopt;
         return MetricValue{*b / *a, 0.0};
       }},
      {"seconds", "B's wall time, whole run or .STAGE, s", P::kNotAllowed, true, false,
       [](const Comparison& c, const std::string& stage) { return Of(Seconds(c, stage).second); }},
      {"stages_changed", "number of stages whose results differ", P::kNotAllowed, false, false,
       [](const Comparison& c, const std::string&) {
         return std::optional<MetricValue>(MetricValue{static_cast<double>(c.DifferentStages()), 0.0});
       }},
      {"stage_changed", "=STAGE (or =any): the stage's results differ (its keys differ)", P::kNotAllowed, false, true,
       [](const Comparison& c, const std::string& stage) -> std::optional<MetricValue> {
         if (stage == "any") return MetricValue{c.Identical() ? 0.0 : 1.0, 0.0};
         const StageComparison* s = c.Stage(stage);
         if (s == nullptr) return std::nullopt;
         return MetricValue{s->identical() ? 0.0 : 1.0, 0.0};
       }},
  };
}

std::string FailRulesHelp() {
  std::string out =
      "--fail-on RULES: comma-separated METRIC[.STAGE] OP VALUE, OP one of > >= < <= = == !=, VALUE a number\n"
      "(with % where noted) or, for stage_changed, a stage name. A rule that fires makes the exit code 5, and so\n"
      "does a rule whose metric is missing (a failed run, a stage not run, no ground truth), unless written\n"
      "METRIC?: e.g. ate_increase?>10% is only reported as not evaluated then. Every rule fails when B's latest\n"
      "attempt failed after B (WORK/runs/NAME.failed beside it): the rules would judge an older run.\n"
      "Example: --fail-on 'ate_increase>10%,success_rate<95%,time_ratio>1.5,stage_changed=decode'\n"
      "Metrics (B is the candidate, A the baseline):\n";
  for (const FailMetric& m : FailMetrics()) out += fmt::format("  {:<22} {}\n", m.name, m.doc);
  return out;
}

std::vector<FailRule> ParseFailRules(const std::string& rules) {
  const std::vector<FailMetric> metrics = FailMetrics();
  std::vector<FailRule> out;
  size_t start = 0;
  while (true) {
    const size_t comma = rules.find(',', start);
    out.push_back(
        ParseRule(rules.substr(start, comma == std::string::npos ? std::string::npos : comma - start), metrics));
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  return out;
}

std::vector<RuleOutcome> EvaluateFailRules(const std::vector<FailRule>& rules, const Comparison& comparison) {
  const std::vector<FailMetric> metrics = FailMetrics();
  std::vector<RuleOutcome> out;
  for (const FailRule& rule : rules) {
    const FailMetric* m = nullptr;
    for (const FailMetric& candidate : metrics)
      if (candidate.name == rule.metric) m = &candidate;
    if (m == nullptr) throw UsageError(fmt::format("--fail-on '{}': unknown metric '{}'", rule.text, rule.metric));
    const std::string stage = m->stage_valued ? rule.name : rule.qualifier;
    if (!stage.empty() && stage != "any" && comparison.Stage(stage) == nullptr) {
      std::string names;
      for (const StageComparison& s : comparison.stages) names += (names.empty() ? "" : ", ") + s.name;
      throw UsageError(
          fmt::format("--fail-on '{}': no stage '{}' in either run (stages: {})", rule.text, stage, names));
    }
    RuleOutcome o;
    o.rule = rule;
    if (comparison.b.later_failure) {
      o.missing = true;
      o.message = fmt::format("{}: MISSING (B's latest attempt failed after this run: {}; the rule would judge an "
                              "older run)",
                              rule.text, comparison.b.later_failure->string());
      out.push_back(o);
      continue;
    }
    const std::optional<MetricValue> v = m->value(comparison, stage);
    if (!v) {
      o.missing = !rule.optional;
      o.message = fmt::format("{}: {} ({})", rule.text, rule.optional ? "not evaluated" : "MISSING",
                              MissingReason(comparison, rule.metric));
      out.push_back(o);
      continue;
    }
    o.evaluated = true;
    o.value = v->value;
    if (m->stage_valued) {
      o.threshold = 1.0;
      o.fired = rule.op == RuleOp::kEqual ? v->value == 1.0 : v->value != 1.0;
      o.message = fmt::format("{}: {} ({} {})", rule.text, o.fired ? "FIRED" : "ok", stage,
                              v->value == 1.0 ? "changed" : "unchanged");
    } else {
      o.threshold = !rule.percent                             ? rule.value
                    : m->percent == PercentMeaning::kFraction ? rule.value / 100.0
                                                              : rule.value / 100.0 * std::abs(v->reference);
      o.fired = Holds(o.value, rule.op, o.threshold);
      // "ok (ate_increase = 0.00245; fires when > 0.00246)": the value, then the rule's threshold in
      // the metric's own unit (a percentage already turned into it).
      o.message = fmt::format("{}: {} ({} = {:.6g}; fires when {} {:.6g})", rule.text, o.fired ? "FIRED" : "ok",
                              rule.qualifier.empty() ? rule.metric : rule.metric + "." + rule.qualifier, o.value,
                              OpText(rule.op), o.threshold);
    }
    out.push_back(o);
  }
  return out;
}

}  // namespace recon
