# Localisation of a session against a saved run's map.
recon_add_module(stage_localize
  SOURCES localize.cc
  PUBLIC_DEPS stage_features stage_optimisation stage_registration recon_stage recon_config recon_core
  PRIVATE_DEPS stage_loop_closure_core stage_optimisation_core fmt::fmt)
