# The pose graph (types, g2o text and JSON) and its Ceres optimiser. Ceres is a private dependency:
# public headers speak Eigen and the standard library only.
find_package(Ceres REQUIRED)

recon_add_module(stage_optimisation_core
  SOURCES pose_graph.cc optimiser.cc anchoring.cc rigid_placement.cc
  PUBLIC_DEPS recon_core recon_config Eigen3::Eigen nlohmann_json::nlohmann_json
  PRIVATE_DEPS Ceres::ceres fmt::fmt)

recon_add_module(stage_optimisation
  SOURCES optimisation_stage.cc
  PUBLIC_DEPS stage_optimisation_core stage_loop_closure stage_registration stage_imu recon_stage
  PRIVATE_DEPS fmt::fmt)
