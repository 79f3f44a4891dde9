// configs/default.yaml documents every option with its built-in default.
#include <gtest/gtest.h>
#include <yaml-cpp/yaml.h>

#include <sstream>

#include "pipeline/run/pipeline_config.h"
#include "tests/support/test_support.h"

namespace recon {
namespace {

TEST(DefaultConfigTest, DefaultYamlHasEveryKeyWithTheBuiltInValue) {
  const auto file = test::SourceDir() / "configs" / "default.yaml";
  PipelineConfig from_file;
  ConfigLoader loader = LoadConfig(&from_file, file, {});
  PipelineConfig builtin;
  ConfigLoader defaults = MakeConfigLoader(&builtin);
  EXPECT_EQ(loader.ToJson(), defaults.ToJson()) << "configs/default.yaml disagrees with the built-in defaults";
  const YAML::Node root = YAML::LoadFile(file.string());
  for (const ConfigSection& s : defaults.sections())
    for (const std::string& key : FieldNames(s.describe))
      EXPECT_TRUE(root[s.name] && root[s.name][key]) << s.name << "." << key << " is not documented in default.yaml";
}

TEST(DefaultConfigTest, EveryFieldHasADocLine) {
  PipelineConfig c;
  std::istringstream yaml(MakeConfigLoader(&c).EmitYaml());
  std::string line;
  while (std::getline(yaml, line)) {
    if (line.rfind("  ", 0) == 0) {
      EXPECT_NE(line.find(" # "), std::string::npos) << "no documentation: " << line;
    }
  }
}

// One spelling per kind of setting: an angle always says its unit (degrees or radians), so that
// registration.agree_rotation_deg and vote.agree_rotation_deg cannot mean different things.
TEST(DefaultConfigTest, AnglesCarryTheirUnitInTheName) {
  PipelineConfig c;
  const ConfigLoader loader = MakeConfigLoader(&c);
  size_t angles = 0;
  for (const ConfigSection& s : loader.sections())
    for (const std::string& key : FieldNames(s.describe)) {
      // Angle-valued: a word of the name (between underscores) is "rotation" or "angle".
      const std::string words = "_" + key + "_";
      const bool angle = words.find("_rotation_") != std::string::npos || words.find("_angle_") != std::string::npos;
      if (!angle) continue;
      ++angles;
      const bool unit = key.find("_deg") != std::string::npos || key.find("_rad") != std::string::npos;
      EXPECT_TRUE(unit) << s.name << "." << key << ": an angle without its unit in the name";
    }
  EXPECT_GE(angles, 8u);
}

}  // namespace
}  // namespace recon
