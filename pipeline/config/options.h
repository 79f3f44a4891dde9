// Typed options: each stage's Options struct describes its fields once, through an OptionVisitor,
// and that one description drives YAML parsing, range checks, the canonical form hashed into cache
// keys, and the effective-config dump.
#pragma once

#include <functional>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

namespace recon {

// What a field accepts, beyond its type.
struct FieldSpec {
  double min = -std::numeric_limits<double>::infinity();  // inclusive bounds for numbers
  double max = std::numeric_limits<double>::infinity();
  bool open_min = false;             // true: min itself is not allowed (x > min)
  bool open_max = false;             // true: max itself is not allowed (x < max)
  std::vector<std::string> choices;  // allowed values for strings (empty: any)
  bool in_key = true;                // false: does not change results (threads, verbosity)
  std::string doc;                   // one line with the unit
  // The field's name before it was renamed (e.g. to put its unit in the name). Configs may still use
  // it for one release, with a warning; cache keys keep it for good, so a rename recomputes nothing.
  std::string former_name;

  FieldSpec& Doc(std::string d) {
    doc = std::move(d);
    return *this;
  }
  FieldSpec& OpenMin() {
    open_min = true;
    return *this;
  }
  FieldSpec& OpenMax() {
    open_max = true;
    return *this;
  }
  FieldSpec& RenamedFrom(std::string old) {
    former_name = std::move(old);
    return *this;
  }
};

inline FieldSpec Range(double min, double max) {
  FieldSpec s;
  s.min = min;
  s.max = max;
  return s;
}
inline FieldSpec AtLeast(double min) { return Range(min, std::numeric_limits<double>::infinity()); }
inline FieldSpec OneOf(std::vector<std::string> choices) {
  FieldSpec s;
  s.choices = std::move(choices);
  return s;
}
inline FieldSpec Any() { return FieldSpec(); }
inline FieldSpec NotInKey(FieldSpec s = FieldSpec()) {
  s.in_key = false;
  return s;
}

// Visits the fields of an options struct. Implementations read YAML, write canonical text, etc.
class OptionVisitor {
 public:
  virtual ~OptionVisitor() = default;
  virtual void Field(const char* name, bool* value, const FieldSpec& spec) = 0;
  virtual void Field(const char* name, int* value, const FieldSpec& spec) = 0;
  virtual void Field(const char* name, double* value, const FieldSpec& spec) = 0;
  virtual void Field(const char* name, std::string* value, const FieldSpec& spec) = 0;
  virtual void Field(const char* name, std::vector<double>* value, const FieldSpec& spec) = 0;
};

// A violated constraint found by an Options::Check(); the loader adds the file and line.
class OptionError : public std::runtime_error {
 public:
  OptionError(std::string key, const std::string& message) : std::runtime_error(message), key_(std::move(key)) {}
  const std::string& key() const { return key_; }  // field name within its section

 private:
  std::string key_;
};

// Canonical text of an options struct for cache keys: "name=value;" for every in-key field, in
// declaration order (a renamed field under its former name); doubles with 17 significant digits. `Opts` has Describe(OptionVisitor&).
std::string CanonicalOptions(const std::function<void(OptionVisitor&)>& describe);

template <class Opts>
std::string CanonicalOf(const Opts& opts) {
  Opts copy = opts;
  return CanonicalOptions([&](OptionVisitor& v) { copy.Describe(v); });
}

// The names of the fields an options struct declares, in order.
std::vector<std::string> FieldNames(const std::function<void(OptionVisitor&)>& describe);

// What is wrong with a value under its spec ("value 9 is out of range: expected in [1, 5]",
// "'x' is not one of: a, b"), or "" when it is allowed. The YAML loader and CheckSpecs both use these,
// so a range is written once, in Describe.
std::string RangeViolation(double value, const FieldSpec& spec);
std::string ChoiceViolation(const std::string& value, const FieldSpec& spec);

// Throws OptionError for the first field whose value its FieldSpec does not allow. Every Options
// struct's Check() starts here and adds only what involves several fields.
void CheckFieldSpecs(const std::function<void(OptionVisitor&)>& describe);

template <class Opts>
void CheckSpecs(const Opts& opts) {
  Opts copy = opts;
  CheckFieldSpecs([&](OptionVisitor& v) { copy.Describe(v); });
}

}  // namespace recon
