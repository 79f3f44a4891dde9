# Keyframe bundle adjustment: the Ceres problem (bundle_adjustment.cc, Ceres private) and the stage.
find_package(Ceres REQUIRED)

recon_add_module(stage_ba_core
  SOURCES bundle_adjustment.cc
  PUBLIC_DEPS recon_core Eigen3::Eigen
  PRIVATE_DEPS stage_optimisation_core Ceres::ceres fmt::fmt)

recon_add_module(stage_ba
  SOURCES ba_stage.cc
  PUBLIC_DEPS stage_ba_core stage_optimisation stage_features stage_registration stage_loop_closure recon_stage recon_config
  PRIVATE_DEPS fmt::fmt)
