// A config file (YAML, one section per stage), through the loader `recon run --config` uses: the real
// sections and options, then every section's cross-field checks. What is accepted must also survive
// its own effective-config dump: EmitYaml's text, loaded again, is accepted and gives the same values.
#include "pipeline/core/error.h"
#include "pipeline/run/pipeline_config.h"
#include "tests/fuzz/fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace recon;
  const std::string text(fuzz::AsText(data, size));
  std::string emitted;
  nlohmann::json values;
  bool accepted = false;
  fuzz::ExpectReturnOrError("config_yaml", [&] {
    PipelineConfig config;
    ConfigLoader loader = MakeConfigLoader(&config);
    loader.ApplyText(text, "config.yaml");
    loader.CheckAll();
    emitted = loader.EmitYaml();
    values = loader.ToJson();
    accepted = true;
  });
  if (!accepted) return 0;
  try {
    PipelineConfig again;
    ConfigLoader loader = MakeConfigLoader(&again);
    loader.ApplyText(emitted, "effective config");
    loader.CheckAll();
    fuzz::Require(loader.ToJson() == values, "config_yaml",
                  "the effective config reads back different values:\n" + emitted);
  } catch (const std::exception& e) {
    fuzz::Require(false, "config_yaml", std::string("the effective config does not load again: ") + e.what());
  }
  return 0;
}
