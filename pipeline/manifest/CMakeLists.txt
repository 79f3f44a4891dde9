# recon_manifest: the run manifest (run.json / run.failed.json) read, written and versioned in one
# place, and where the run folders keep it. Below the run layer and beside report / compare, which
# read manifests through it; it knows no stage.
recon_add_module(recon_manifest
  SOURCES run_manifest.cc run_layout.cc
  PUBLIC_DEPS recon_core nlohmann_json::nlohmann_json
  PRIVATE_DEPS fmt::fmt)
