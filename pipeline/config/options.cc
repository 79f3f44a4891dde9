#include "pipeline/config/options.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

namespace recon {
namespace {

class CanonicalWriter : public OptionVisitor {
 public:
  void Field(const char* name, bool* v, const FieldSpec& s) override { Add(name, s, *v ? "true" : "false"); }
  void Field(const char* name, int* v, const FieldSpec& s) override { Add(name, s, std::to_string(*v)); }
  void Field(const char* name, double* v, const FieldSpec& s) override { Add(name, s, fmt::format("{:.17g}", *v)); }
  void Field(const char* name, std::string* v, const FieldSpec& s) override {
    Add(name, s, fmt::format("\"{}\"", *v));
  }
  void Field(const char* name, std::vector<double>* v, const FieldSpec& s) override {
    std::string text = "[";
    for (size_t i = 0; i < v->size(); ++i) text += fmt::format("{}{:.17g}", i ? "," : "", (*v)[i]);
    Add(name, s, text + "]");
  }
  std::string out;

 private:
  void Add(const char* name, const FieldSpec& s, const std::string& value) {
    if (s.in_key) out += fmt::format("{}={};", s.former_name.empty() ? name : s.former_name.c_str(), value);
  }
};

class NameCollector : public OptionVisitor {
 public:
  void Field(const char* name, bool*, const FieldSpec&) override { names.push_back(name); }
  void Field(const char* name, int*, const FieldSpec&) override { names.push_back(name); }
  void Field(const char* name, double*, const FieldSpec&) override { names.push_back(name); }
  void Field(const char* name, std::string*, const FieldSpec&) override { names.push_back(name); }
  void Field(const char* name, std::vector<double>*, const FieldSpec&) override { names.push_back(name); }
  std::vector<std::string> names;
};

class SpecChecker : public OptionVisitor {
 public:
  void Field(const char*, bool*, const FieldSpec&) override {}
  void Field(const char* name, int* v, const FieldSpec& s) override { Check(name, RangeViolation(*v, s)); }
  void Field(const char* name, double* v, const FieldSpec& s) override {
    Check(name, std::isfinite(*v) ? RangeViolation(*v, s) : "must be a finite number");
  }
  void Field(const char* name, std::string* v, const FieldSpec& s) override { Check(name, ChoiceViolation(*v, s)); }
  void Field(const char* name, std::vector<double>* v, const FieldSpec& s) override {
    for (double x : *v) Check(name, RangeViolation(x, s));
  }

 private:
  static void Check(const char* name, const std::string& violation) {
    if (!violation.empty()) throw OptionError(name, violation);
  }
};

}  // namespace

std::string RangeViolation(double x, const FieldSpec& spec) {
  const bool above = spec.open_min ? x > spec.min : x >= spec.min;
  const bool below = spec.open_max ? x < spec.max : x <= spec.max;
  if (above && below) return "";
  std::string range;
  if (std::isinf(spec.max))
    range = fmt::format("{} {}", spec.open_min ? ">" : ">=", spec.min);
  else if (std::isinf(spec.min))
    range = fmt::format("{} {}", spec.open_max ? "<" : "<=", spec.max);
  else
    range = fmt::format("in {}{}, {}{}", spec.open_min ? "(" : "[", spec.min, spec.max, spec.open_max ? ")" : "]");
  return fmt::format("value {} is out of range: expected {}", x, range);
}

std::string ChoiceViolation(const std::string& value, const FieldSpec& spec) {
  if (spec.choices.empty() || std::find(spec.choices.begin(), spec.choices.end(), value) != spec.choices.end())
    return "";
  std::string list;
  for (const std::string& c : spec.choices) list += (list.empty() ? "" : ", ") + c;
  return fmt::format("'{}' is not one of: {}", value, list);
}

void CheckFieldSpecs(const std::function<void(OptionVisitor&)>& describe) {
  SpecChecker c;
  describe(c);
}

std::string CanonicalOptions(const std::function<void(OptionVisitor&)>& describe) {
  CanonicalWriter w;
  describe(w);
  return w.out;
}

std::vector<std::string> FieldNames(const std::function<void(OptionVisitor&)>& describe) {
  NameCollector c;
  describe(c);
  return c.names;
}

}  // namespace recon
