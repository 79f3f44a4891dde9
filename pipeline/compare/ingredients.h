// Reading cache-key ingredients back: the canonical option strings ("name=value;" per field, the
// sections of a multi-section stage joined by '|') and the manifests' inputs, values and stage
// version, so that a comparison can say which option, input or version made two keys differ.
#pragma once

#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace recon {

// An option (or any named value) that differs: `a` or `b` is "(absent)" when one side lacks it.
struct OptionChange {
  std::string key;  // "section.name"
  std::string a;
  std::string b;
};

// Parses a canonical option string into "section.name" -> value. The i-th '|'-separated part is
// named sections[i]; with a different number of parts, `fallback` (and "#i" beyond the first).
// Quotes and brackets are respected, so a quoted value may hold ';' or '|'.
std::map<std::string, std::string> ParseCanonicalOptions(const std::string& canonical,
                                                         const std::vector<std::string>& sections,
                                                         const std::string& fallback);

// A value as people write it: numbers in shortest round-trip form ("0.050000000000000003" -> "0.05"),
// also inside "[...]" lists; other text unchanged.
std::string PrettyOptionValue(const std::string& value);

// The keys whose values differ between two maps (sorted by key).
std::vector<OptionChange> DiffOptionMaps(const std::map<std::string, std::string>& a,
                                         const std::map<std::string, std::string>& b);

// The effective config of run.json ({"section": {"key": value}}) as "section.key" -> pretty value.
std::map<std::string, std::string> FlattenConfig(const nlohmann::json& config);

// Why two ingredient records differ.
struct IngredientDiff {
  std::vector<std::string> reasons;                  // one line each
  nlohmann::json detail = nlohmann::json::object();  // {"stage_version", "options", "inputs", "values"}
};

// Compares the "ingredients" of two cache manifests of `stage`. `sections` names the parts of the
// canonical options (run.json "stage_sections"); `key_owner` maps every item key of both runs to
// its stage, so that an input key is recognised as an upstream result ("inputs changed upstream
// (decode)") rather than a content hash of an input file.
IngredientDiff DiffIngredients(const nlohmann::json& a, const nlohmann::json& b, const std::string& stage,
                               const std::vector<std::string>& sections,
                               const std::map<std::string, std::string>& key_owner);

// Shortens long text to `max` characters with an ellipsis (graphs and camera strings in values).
std::string Abbreviate(const std::string& text, size_t max);

}  // namespace recon
