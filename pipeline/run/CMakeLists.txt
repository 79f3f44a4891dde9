recon_add_module(recon_run_core
  SOURCES cached_item.cc context.cc progress.cc run_folder.cc
  PUBLIC_DEPS recon_cache recon_core recon_manifest
  PRIVATE_DEPS TBB::tbb nlohmann_json::nlohmann_json fmt::fmt)

recon_add_module(recon_pipeline
  SOURCES pipeline.cc pipeline_config.cc stage_table.cc run_manifest.cc batch.cc batch_sessions.cc
  PUBLIC_DEPS recon_run_core recon_config recon_eval stage_decode stage_depth_filter stage_features
              stage_registration stage_loop_closure stage_optimisation stage_export
  PRIVATE_DEPS nlohmann_json::nlohmann_json)
