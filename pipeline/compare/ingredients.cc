#include "pipeline/compare/ingredients.h"

#include <fmt/format.h>

#include <set>

#include "pipeline/core/text.h"

namespace recon {
namespace {

// Splits on `sep` outside double quotes and square brackets (canonical strings do not escape quotes:
// a quoted value runs to the next quote).
std::vector<std::string> SplitTopLevel(const std::string& text, char sep) {
  std::vector<std::string> parts;
  std::string current;
  bool quoted = false;
  int depth = 0;
  for (char c : text) {
    if (c == '"') quoted = !quoted;
    if (!quoted && c == '[') ++depth;
    if (!quoted && c == ']' && depth > 0) --depth;
    if (c == sep && !quoted && depth == 0) {
      parts.push_back(current);
      current.clear();
      continue;
    }
    current += c;
  }
  parts.push_back(current);
  return parts;
}

std::string JoinNames(const std::vector<std::string>& names) {
  std::string out;
  for (const std::string& n : names) out += (out.empty() ? "" : ", ") + n;
  return out;
}

std::string JsonText(const nlohmann::json& j) { return j.is_string() ? j.get<std::string>() : j.dump(); }

}  // namespace

std::string Abbreviate(const std::string& text, size_t max) {
  std::string one_line = text;
  for (char& c : one_line)
    if (c == '\n' || c == '\r') c = ' ';
  if (one_line.size() <= max) return one_line;
  return one_line.substr(0, max > 3 ? max - 3 : 0) + "...";
}

std::string PrettyOptionValue(const std::string& value) {
  if (value.size() >= 2 && value.front() == '"' && value.back() == '"') return value.substr(1, value.size() - 2);
  if (value.size() >= 2 && value.front() == '[' && value.back() == ']') {
    std::string out = "[";
    const std::vector<std::string> items = SplitTopLevel(value.substr(1, value.size() - 2), ',');
    for (size_t i = 0; i < items.size(); ++i) out += (i ? "," : "") + PrettyOptionValue(items[i]);
    return out + "]";
  }
  double d = 0;
  if (ParseDouble(value, &d)) return fmt::format("{}", d);
  return value;
}

std::map<std::string, std::string> ParseCanonicalOptions(const std::string& canonical,
                                                         const std::vector<std::string>& sections,
                                                         const std::string& fallback) {
  std::map<std::string, std::string> out;
  if (canonical.empty()) return out;
  const std::vector<std::string> parts = SplitTopLevel(canonical, '|');
  for (size_t i = 0; i < parts.size(); ++i) {
    const std::string section = parts.size() == sections.size() ? sections[i]
                                : i == 0                        ? fallback
                                                                : fmt::format("{}#{}", fallback, i);
    for (const std::string& field : SplitTopLevel(parts[i], ';')) {
      if (field.empty()) continue;
      const size_t eq = field.find('=');
      if (eq == std::string::npos) {
        out[section + "." + field] = "";
        continue;
      }
      out[section + "." + field.substr(0, eq)] = PrettyOptionValue(field.substr(eq + 1));
    }
  }
  return out;
}

std::vector<OptionChange> DiffOptionMaps(const std::map<std::string, std::string>& a,
                                         const std::map<std::string, std::string>& b) {
  std::set<std::string> keys;
  for (const auto& [k, v] : a) keys.insert(k);
  for (const auto& [k, v] : b) keys.insert(k);
  std::vector<OptionChange> out;
  for (const std::string& k : keys) {
    const auto ia = a.find(k), ib = b.find(k);
    const std::string va = ia == a.end() ? "(absent)" : ia->second;
    const std::string vb = ib == b.end() ? "(absent)" : ib->second;
    if (va != vb) out.push_back({k, va, vb});
  }
  return out;
}

std::map<std::string, std::string> FlattenConfig(const nlohmann::json& config) {
  std::map<std::string, std::string> out;
  if (!config.is_object()) return out;
  for (const auto& [section, fields] : config.items()) {
    if (!fields.is_object()) {
      out[section] = JsonText(fields);
      continue;
    }
    for (const auto& [key, value] : fields.items()) out[section + "." + key] = JsonText(value);
  }
  return out;
}

IngredientDiff DiffIngredients(const nlohmann::json& a, const nlohmann::json& b, const std::string& stage,
                               const std::vector<std::string>& sections,
                               const std::map<std::string, std::string>& key_owner) {
  IngredientDiff d;
  const nlohmann::json va = a.value("stage_version", nlohmann::json()), vb = b.value("stage_version", nlohmann::json());
  if (va != vb) {
    d.reasons.push_back(fmt::format("stage version {} -> {}", JsonText(va), JsonText(vb)));
    d.detail["stage_version"] = {{"a", va}, {"b", vb}};
  }

  const std::string oa = a.value("options", ""), ob = b.value("options", "");
  if (oa != ob) {
    const auto changes =
        DiffOptionMaps(ParseCanonicalOptions(oa, sections, stage), ParseCanonicalOptions(ob, sections, stage));
    d.detail["options"] = nlohmann::json::array();
    for (const OptionChange& c : changes) {
      d.reasons.push_back(fmt::format("{}: {} -> {}", c.key, c.a, c.b));
      d.detail["options"].push_back({{"key", c.key}, {"a", c.a}, {"b", c.b}});
    }
    if (changes.empty()) d.reasons.push_back("options text differs (same values: field order or format changed)");
  }

  const nlohmann::json ia = a.value("inputs", nlohmann::json::object()),
                       ib = b.value("inputs", nlohmann::json::object());
  std::set<std::string> names;
  for (const auto& [k, v] : ia.items()) names.insert(k);
  for (const auto& [k, v] : ib.items()) names.insert(k);
  std::map<std::string, std::vector<std::string>> upstream;  // owner stage -> input names
  std::vector<std::string> content, only_a, only_b;
  nlohmann::json inputs = nlohmann::json::array();
  for (const std::string& n : names) {
    const std::string ka = ia.contains(n) ? JsonText(ia[n]) : "", kb = ib.contains(n) ? JsonText(ib[n]) : "";
    if (ka == kb) continue;
    nlohmann::json rec = {{"name", n}, {"a", ka}, {"b", kb}, {"upstream", nullptr}};
    if (ka.empty()) {
      only_b.push_back(n);
    } else if (kb.empty()) {
      only_a.push_back(n);
    } else {
      auto owner = key_owner.find(kb);
      if (owner == key_owner.end()) owner = key_owner.find(ka);
      if (owner != key_owner.end()) {
        upstream[owner->second].push_back(n);
        rec["upstream"] = owner->second;
      } else {
        content.push_back(n);
      }
    }
    inputs.push_back(rec);
  }
  for (const auto& [owner, list] : upstream)
    d.reasons.push_back(fmt::format("inputs changed upstream ({}): {}", owner, JoinNames(list)));
  if (!content.empty())
    d.reasons.push_back(stage == "decode" ? fmt::format("input files differ (content): {}", JoinNames(content))
                                          : fmt::format("inputs differ (not results of a stage of either run): {}",
                                                        JoinNames(content)));
  if (!only_a.empty()) d.reasons.push_back("inputs only in A: " + JoinNames(only_a));
  if (!only_b.empty()) d.reasons.push_back("inputs only in B: " + JoinNames(only_b));
  if (!inputs.empty()) d.detail["inputs"] = inputs;

  const nlohmann::json xa = a.value("values", nlohmann::json::object()),
                       xb = b.value("values", nlohmann::json::object());
  std::set<std::string> value_names;
  for (const auto& [k, v] : xa.items()) value_names.insert(k);
  for (const auto& [k, v] : xb.items()) value_names.insert(k);
  nlohmann::json values = nlohmann::json::array();
  for (const std::string& n : value_names) {
    const std::string sa = xa.contains(n) ? JsonText(xa[n]) : "(absent)",
                      sb = xb.contains(n) ? JsonText(xb[n]) : "(absent)";
    if (sa == sb) continue;
    d.reasons.push_back(fmt::format("value '{}': {} -> {}", n, Abbreviate(sa, 48), Abbreviate(sb, 48)));
    values.push_back({{"name", n}, {"a", Abbreviate(sa, 200)}, {"b", Abbreviate(sb, 200)}});
  }
  if (!values.empty()) d.detail["values"] = values;
  if (d.reasons.empty() && a != b) d.reasons.push_back("ingredients differ outside options, inputs and values");
  return d;
}

}  // namespace recon
