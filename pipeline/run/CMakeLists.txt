# recon_pipeline: the runner (the stage table, run folders, run.json, batch), above the stages.
recon_add_module(recon_pipeline
  SOURCES pipeline.cc pipeline_config.cc stage_table.cc run_folder.cc run_manifest.cc batch.cc batch_sessions.cc slurm_batch.cc gc.cc saved_map.cc
  PUBLIC_DEPS recon_stage recon_manifest recon_config recon_eval stage_decode stage_depth_filter stage_features
              stage_registration stage_loop_closure stage_optimisation stage_ba stage_mono stage_localize stage_export
  PRIVATE_DEPS TBB::tbb nlohmann_json::nlohmann_json fmt::fmt)
