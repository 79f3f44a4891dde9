# recon_stage: what a stage is written with (the run context and its worker threads, per-item cached
# stages, session-wide cached items, progress, the stage declaration). Below the stages, above the cache.
recon_add_module(recon_stage
  SOURCES cached_item.cc context.cc progress.cc
  PUBLIC_DEPS recon_cache recon_core recon_manifest
  PRIVATE_DEPS TBB::tbb nlohmann_json::nlohmann_json fmt::fmt)
