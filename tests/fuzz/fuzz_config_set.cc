// `--set section.key=value` assignments: each line of the input is one, applied in order over the
// defaults through the loader `recon run --set` uses, then every section's cross-field checks.
#include "pipeline/core/error.h"
#include "pipeline/run/pipeline_config.h"
#include "tests/fuzz/fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace recon;
  std::vector<std::string> sets;
  const std::string_view text = fuzz::AsText(data, size);
  for (size_t pos = 0; pos <= text.size() && sets.size() < 64;) {
    size_t end = text.find('\n', pos);
    if (end == std::string_view::npos) end = text.size();
    sets.emplace_back(text.substr(pos, end - pos));
    pos = end + 1;
  }
  fuzz::ExpectReturnOrError("config_set", [&] {
    PipelineConfig config;
    ConfigLoader loader = MakeConfigLoader(&config);
    for (const std::string& s : sets) loader.ApplySet(s);
    loader.CheckAll();
  });
  return 0;
}
