// `recon compare --fail-on RULES`: conditions on a comparison that make the command fail (exit
// code kFailOnExitCode), for scripts and CI that gate a change on its effect.
//
// Grammar (whitespace around tokens is ignored):
//   RULES  := RULE { "," RULE }
//   RULE   := METRIC [ "." STAGE ] [ "?" ] OP VALUE
//   OP     := ">" | ">=" | "<" | "<=" | "=" | "==" | "!="
//   VALUE  := NUMBER [ "%" ]            numeric metrics
//           | STAGE | "any"             stage_changed (with "=", "==" or "!=" only)
// "%" means a fraction for rates, ratios and IoU (success_rate<95% is success_rate<0.95) and a
// share of A's value for *_increase / *_drop / *_lost metrics (ate_increase>10%: B's ATE exceeds A's
// by more than 10 % of A's); other metrics take no "%". The metrics are listed by FailMetrics()
// (and `recon compare --help`). A rule whose metric the comparison does not have (a failed run, a
// stage that did not run, no ground truth, no export files) fails the gate as a rule that fired
// does, unless it is written with "?" (ate_increase?>10%): then it is reported as not evaluated.
// So does every rule when B's folder is a complete run whose latest attempt failed after it: the
// rules would judge an older run than the one just made.
#pragma once

#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "pipeline/compare/compare.h"

namespace recon {

// Exit code of `recon compare` when a --fail-on rule fires (README "Exit codes").
constexpr int kFailOnExitCode = 5;

enum class RuleOp { kGreater, kGreaterEqual, kLess, kLessEqual, kEqual, kNotEqual };

// One parsed rule.
struct FailRule {
  std::string text;       // as written (trimmed), for messages
  std::string metric;     // a FailMetrics() name
  std::string qualifier;  // STAGE after "metric." (time_ratio.registration), else empty
  RuleOp op = RuleOp::kGreater;
  double value = 0;      // the number (before "%" is applied)
  bool percent = false;  // the number carried "%"
  std::string name;      // the STAGE value of stage_changed
  bool optional = false;  // written "METRIC?": a missing metric is not a failure
};

// What "%" means for a metric.
enum class PercentMeaning { kNotAllowed, kFraction, kShareOfA };

// A metric's value in a comparison; `reference` is A's value for kShareOfA metrics.
struct MetricValue {
  double value = 0;
  double reference = 0;
};

// One entry of the metric table.
struct FailMetric {
  std::string name;
  std::string doc;  // one line: what it is, with its unit
  PercentMeaning percent = PercentMeaning::kNotAllowed;
  bool takes_stage = false;   // accepts ".STAGE"
  bool stage_valued = false;  // the value is a stage name (stage_changed)
  std::function<std::optional<MetricValue>(const Comparison&, const std::string& stage)> value;
};

// The metric table.
std::vector<FailMetric> FailMetrics();

// The grammar and the metric table as help text.
std::string FailRulesHelp();

// Parses RULES; throws UsageError("--fail-on 'RULE': ...") naming the rule and what was expected.
std::vector<FailRule> ParseFailRules(const std::string& rules);

// The outcome of one rule on one comparison.
struct RuleOutcome {
  FailRule rule;
  bool evaluated = false;  // false: the comparison lacks the metric
  bool fired = false;
  bool missing = false;    // not evaluated, and that fails the gate (the rule is not optional)
  double value = 0;      // the metric's value
  double threshold = 0;  // the rule's value with "%" applied
  std::string message;   // one line for the report
};

// True when an outcome fails the gate: it fired, or its metric is missing.
bool FailsGate(const RuleOutcome& outcome);

// Evaluates the rules; throws UsageError for a STAGE that neither run has.
std::vector<RuleOutcome> EvaluateFailRules(const std::vector<FailRule>& rules, const Comparison& comparison);

}  // namespace recon
