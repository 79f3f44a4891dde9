#include "pipeline/config/config.h"

#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cmath>
#include <set>

#include "pipeline/core/error.h"
#include "pipeline/core/fs.h"
#include "pipeline/core/text.h"

namespace recon {
namespace {

// Levenshtein distance, for "did you mean" hints on unknown keys.
size_t EditDistance(const std::string& a, const std::string& b) {
  std::vector<size_t> row(b.size() + 1);
  for (size_t j = 0; j <= b.size(); ++j) row[j] = j;
  for (size_t i = 1; i <= a.size(); ++i) {
    size_t diag = row[0];
    row[0] = i;
    for (size_t j = 1; j <= b.size(); ++j) {
      const size_t up = row[j];
      row[j] = std::min({row[j] + 1, row[j - 1] + 1, diag + (a[i - 1] == b[j - 1] ? 0 : 1)});
      diag = up;
    }
  }
  return row[b.size()];
}

std::string Suggest(const std::string& name, const std::vector<std::string>& known) {
  std::string best;
  size_t best_d = 3;
  for (const std::string& k : known) {
    const size_t d = EditDistance(name, k);
    if (d < best_d) {
      best_d = d;
      best = k;
    }
  }
  if (!best.empty()) return fmt::format(" (did you mean '{}'?)", best);
  std::string list;
  for (const std::string& k : known) list += (list.empty() ? "" : ", ") + k;
  return fmt::format(" (known: {})", list);
}

std::string Where(const std::string& source, const YAML::Node& node) {
  const YAML::Mark m = node.Mark();
  if (m.line >= 0 && source.rfind("--set", 0) != 0) return fmt::format("{}:{}", source, m.line + 1);
  return source;
}

// Keys that configs of earlier releases may still carry: read with a warning, not rejected as unknown.
struct RetiredKey {
  const char* section;
  const char* key;
  const char* why;
};
constexpr RetiredKey kRetiredKeys[] = {
    {"optimisation", "threads",
     "the pose-graph solve runs on one thread so that its result does not depend on the thread count, and "
     "run.threads (--threads) bounds every thread of a run"},
};

const char* RetiredWhy(const std::string& section, const std::string& key) {
  for (const RetiredKey& r : kRetiredKeys)
    if (section == r.section && key == r.key) return r.why;
  return nullptr;
}

// Reads the fields of one section from a YAML map, checking types, ranges and unknown keys.
class YamlReader : public OptionVisitor {
 public:
  YamlReader(const YAML::Node& map, std::string section, std::string source,
             std::map<std::string, std::string>* sources, std::vector<std::string>* warnings)
      : map_(map), section_(std::move(section)), source_(std::move(source)), sources_(sources),
        warnings_(warnings) {}

  void Field(const char* name, bool* v, const FieldSpec& spec) override {
    const YAML::Node n = Take(name, spec);
    if (!n) return;
    const std::string s = Scalar(name, n);
    if (s == "true" || s == "yes" || s == "on") *v = true;
    else if (s == "false" || s == "no" || s == "off") *v = false;
    else Fail(name, n, fmt::format("expected true or false, got '{}'", s));
  }
  void Field(const char* name, int* v, const FieldSpec& spec) override {
    const YAML::Node n = Take(name, spec);
    if (!n) return;
    const std::string s = Scalar(name, n);
    long long x;
    if (!ParseInt(s, &x)) Fail(name, n, fmt::format("expected an integer, got '{}'", s));
    CheckRange(name, n, static_cast<double>(x), spec);
    *v = static_cast<int>(x);
  }
  void Field(const char* name, double* v, const FieldSpec& spec) override {
    const YAML::Node n = Take(name, spec);
    if (!n) return;
    *v = Number(name, n, Scalar(name, n));
    CheckRange(name, n, *v, spec);
  }
  void Field(const char* name, std::string* v, const FieldSpec& spec) override {
    const YAML::Node n = Take(name, spec);
    if (!n) return;
    const std::string s = n.IsNull() ? std::string() : Scalar(name, n);
    if (const std::string why = ChoiceViolation(s, spec); !why.empty()) Fail(name, n, why);
    *v = s;
  }
  void Field(const char* name, std::vector<double>* v, const FieldSpec& spec) override {
    const YAML::Node n = Take(name, spec);
    if (!n) return;
    if (!n.IsSequence()) Fail(name, n, "expected a list of numbers like [1, 2, 3]");
    std::vector<double> out;
    for (const YAML::Node& e : n) {
      if (!e.IsScalar()) Fail(name, e, "expected a list of numbers");
      out.push_back(Number(name, e, e.Scalar()));
      CheckRange(name, e, out.back(), spec);
    }
    *v = out;
  }

  // Fails on any key of the map that no field claimed; a retired key is a warning instead.
  void RejectUnknown(const std::vector<std::string>& known) const {
    for (const auto& kv : map_) {
      if (!kv.first.IsScalar())
        throw ConfigError(fmt::format("{}: a key of section '{}' is a map or a list, not a name",
                                      Where(source_, kv.first), section_));
      const std::string key = kv.first.Scalar();
      if (seen_.count(key) != 0) continue;
      if (const char* why = RetiredWhy(section_, key)) {
        warnings_->push_back(fmt::format("{}: {}.{} is no longer used and is ignored: {}; remove it",
                                         Where(source_, kv.first), section_, key, why));
        continue;
      }
      throw ConfigError(fmt::format("{}: unknown key '{}.{}'{}", Where(source_, kv.first), section_, key,
                                    Suggest(key, known)));
    }
  }

 private:
  // The field's node, under its name or (for one release after a rename) its former name.
  YAML::Node Take(const char* name, const FieldSpec& spec) {
    const YAML::Node n = map_[name];
    if (spec.former_name.empty()) return Record(name, n);
    const YAML::Node old = map_[spec.former_name];
    if (old && n)
      throw ConfigError(fmt::format("{}: {}.{} and its former name {}.{} are both set; keep only {}",
                                    Where(source_, old), section_, name, section_, spec.former_name, name));
    if (old) {
      seen_.insert(spec.former_name);
      warnings_->push_back(fmt::format("{}: {}.{} is now called {}.{} (the old name is accepted until the next "
                                       "release)",
                                       Where(source_, old), section_, spec.former_name, section_, name));
      (*sources_)[section_ + "." + name] = Where(source_, old);
      return old;
    }
    return Record(name, n);
  }
  YAML::Node Record(const char* name, const YAML::Node& n) {
    if (!n) return n;
    seen_.insert(name);
    (*sources_)[section_ + "." + name] = Where(source_, n);
    return n;
  }
  std::string Scalar(const char* name, const YAML::Node& n) const {
    if (!n.IsScalar()) Fail(name, n, "expected a single value");
    return n.Scalar();
  }
  double Number(const char* name, const YAML::Node& n, const std::string& s) const {
    double x;
    if (!ParseDouble(s, &x) || !std::isfinite(x)) Fail(name, n, fmt::format("expected a number, got '{}'", s));
    return x;
  }
  void CheckRange(const char* name, const YAML::Node& n, double x, const FieldSpec& spec) const {
    if (const std::string why = RangeViolation(x, spec); !why.empty()) Fail(name, n, why);
  }
  [[noreturn]] void Fail(const char* name, const YAML::Node& n, const std::string& what) const {
    throw ConfigError(fmt::format("{}: {}.{}: {}", Where(source_, n), section_, name, what));
  }

  const YAML::Node map_;
  std::string section_;
  std::string source_;
  std::map<std::string, std::string>* sources_;
  std::vector<std::string>* warnings_;
  std::set<std::string> seen_;
};

// Writes "  name: value  # doc" lines.
class YamlEmitter : public OptionVisitor {
 public:
  void Field(const char* name, bool* v, const FieldSpec& s) override { Line(name, *v ? "true" : "false", s); }
  void Field(const char* name, int* v, const FieldSpec& s) override { Line(name, std::to_string(*v), s); }
  void Field(const char* name, double* v, const FieldSpec& s) override { Line(name, fmt::format("{}", *v), s); }
  void Field(const char* name, std::string* v, const FieldSpec& s) override {
    // Quoted where YAML needs it ("a #b", "x: y", "[a", ""), so that the dump reads back as the same text.
    YAML::Emitter e;
    e << *v;
    Line(name, e.c_str(), s);
  }
  void Field(const char* name, std::vector<double>* v, const FieldSpec& s) override {
    std::string text = "[";
    for (size_t i = 0; i < v->size(); ++i) text += fmt::format("{}{}", i ? ", " : "", (*v)[i]);
    Line(name, text + "]", s);
  }
  std::string out;

 private:
  void Line(const char* name, const std::string& value, const FieldSpec& s) {
    std::string line = fmt::format("  {}: {}", name, value);
    if (!s.doc.empty()) line = fmt::format("{:<34} # {}", line, s.doc);
    out += line + "\n";
  }
};

class JsonEmitter : public OptionVisitor {
 public:
  void Field(const char* name, bool* v, const FieldSpec& spec) override { out[name] = *v; }
  void Field(const char* name, int* v, const FieldSpec&) override { out[name] = *v; }
  void Field(const char* name, double* v, const FieldSpec&) override { out[name] = *v; }
  void Field(const char* name, std::string* v, const FieldSpec&) override { out[name] = *v; }
  void Field(const char* name, std::vector<double>* v, const FieldSpec&) override { out[name] = *v; }
  nlohmann::json out = nlohmann::json::object();
};

}  // namespace

nlohmann::json ConfigLoader::ToJson() const {
  nlohmann::json out = nlohmann::json::object();
  for (const ConfigSection& s : sections_) {
    JsonEmitter e;
    s.describe(e);
    out[s.name] = e.out;
  }
  return out;
}

ConfigLoader::ConfigLoader(std::vector<ConfigSection> sections) : sections_(std::move(sections)) {}

const ConfigSection* ConfigLoader::Find(const std::string& name) const {
  for (const ConfigSection& s : sections_)
    if (s.name == name) return &s;
  return nullptr;
}

void ConfigLoader::ApplyFile(const std::filesystem::path& path) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) throw ConfigError(path.string() + ": config file does not exist");
  auto text = TryReadFile(path);
  if (!text) throw ConfigError(path.string() + ": cannot read config file");
  ApplyText(*text, path.string());
}

void ConfigLoader::ApplyText(const std::string& text, const std::string& source) {
  YAML::Node root;
  try {
    root = YAML::Load(text);
  } catch (const YAML::Exception& e) {
    throw ConfigError(fmt::format("{}:{}: YAML syntax error: {}", source, e.mark.line + 1, e.msg));
  }
  if (!root || root.IsNull()) return;
  if (!root.IsMap()) throw ConfigError(source + ": expected a map of sections (decode:, depth_filter:, ...)");
  std::vector<std::string> names;
  for (const ConfigSection& s : sections_) names.push_back(s.name);
  for (const auto& kv : root) {
    if (!kv.first.IsScalar())
      throw ConfigError(fmt::format("{}: a section name is a map or a list, not a name", Where(source, kv.first)));
    const std::string name = kv.first.Scalar();
    const ConfigSection* section = Find(name);
    if (section == nullptr)
      throw ConfigError(fmt::format("{}: unknown section '{}'{}", Where(source, kv.first), name, Suggest(name, names)));
    if (kv.second.IsNull()) continue;
    if (!kv.second.IsMap())
      throw ConfigError(fmt::format("{}: section '{}' must be a map of key: value", Where(source, kv.second), name));
    YamlReader reader(kv.second, name, source, &sources_, &warnings_);
    section->describe(reader);
    reader.RejectUnknown(FieldNames(section->describe));
  }
}

void ConfigLoader::ApplySet(const std::string& assignment) {
  const size_t eq = assignment.find('=');
  const size_t dot = assignment.find('.');
  if (eq == std::string::npos || dot == std::string::npos || dot > eq)
    throw ConfigError(fmt::format("--set {}: expected section.key=value, e.g. depth_filter.kernel=5", assignment));
  const std::string section = assignment.substr(0, dot);
  const std::string key = assignment.substr(dot + 1, eq - dot - 1);
  const std::string value = assignment.substr(eq + 1);
  YAML::Node root;
  try {
    root[section][key] = YAML::Load(value.empty() ? std::string("\"\"") : value);
  } catch (const YAML::Exception& e) {
    throw ConfigError(fmt::format("--set {}: cannot parse the value: {}", assignment, e.msg));
  }
  ApplyText(YAML::Dump(root), "--set " + assignment);
}

void ConfigLoader::CheckAll() const {
  for (const ConfigSection& s : sections_) {
    try {
      s.check();
    } catch (const OptionError& e) {
      const std::string full = s.name + "." + e.key();
      const auto it = sources_.find(full);
      const std::string where = it == sources_.end() ? "default config" : it->second;
      throw ConfigError(fmt::format("{}: {}: {}", where, full, e.what()));
    }
  }
}

std::string ConfigLoader::EmitYaml() const {
  std::string out;
  for (const ConfigSection& s : sections_) {
    YamlEmitter e;
    s.describe(e);
    if (!s.doc.empty()) out += "# " + s.doc + "\n";
    out += s.name + ":\n" + e.out + "\n";
  }
  return out;
}

}  // namespace recon
