// Layered configuration: built-in defaults, then a YAML file, then --set assignments. Every layer is
// checked field by field (type, range, choices); unknown sections and keys are errors naming the
// file and line.
#pragma once

#include <filesystem>
#include <functional>
#include <map>

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "pipeline/config/options.h"

namespace recon {

// One top-level YAML section bound to a live options struct.
struct ConfigSection {
  std::string name;
  std::string doc;                                 // one line describing the section
  std::function<void(OptionVisitor&)> describe;    // visits the struct's fields
  std::function<void()> check;                     // cross-field checks; throws OptionError
};

// Binds a section name to an options struct that has Describe(OptionVisitor&) and Check().
template <class Opts>
ConfigSection MakeSection(std::string name, std::string doc, Opts* opts) {
  return ConfigSection{std::move(name), std::move(doc), [opts](OptionVisitor& v) { opts->Describe(v); },
                       [opts]() { opts->Check(); }};
}

class ConfigLoader {
 public:
  explicit ConfigLoader(std::vector<ConfigSection> sections);

  // Applies a YAML file over the current values. Throws ConfigError ("file:line: section.key: ...").
  void ApplyFile(const std::filesystem::path& path);
  // Applies YAML text; `source` names it in errors.
  void ApplyText(const std::string& text, const std::string& source);
  // Applies one "section.key=value" assignment (value in YAML syntax).
  void ApplySet(const std::string& assignment);
  // Runs every section's Check(); an OptionError becomes a ConfigError naming where the key was set.
  void CheckAll() const;

  // The effective configuration as YAML, one comment per field with its documentation.
  std::string EmitYaml() const;
  // The effective configuration as JSON {section: {key: value}} (for run manifests).
  nlohmann::json ToJson() const;
  // Where each "section.key" was last set ("file:line" or "--set"); defaults are absent.
  const std::map<std::string, std::string>& sources() const { return sources_; }
  const std::vector<ConfigSection>& sections() const { return sections_; }
  // What the user should change although it was accepted ("file:line: a.b is now called a.c ..."), in order.
  const std::vector<std::string>& warnings() const { return warnings_; }

 private:
  const ConfigSection* Find(const std::string& name) const;

  std::vector<ConfigSection> sections_;
  std::map<std::string, std::string> sources_;
  std::vector<std::string> warnings_;
};

}  // namespace recon
