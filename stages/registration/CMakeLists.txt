recon_add_module(stage_registration_core
  SOURCES imu_prediction.cc matching.cc pose_refinement.cc rigid_ransac.cc
  PUBLIC_DEPS stage_features_core stage_decode recon_config recon_core Eigen3::Eigen
  PRIVATE_DEPS fmt::fmt)

# The 3D path: ICP (own Gauss-Newton, voxel-hash correspondences) and global registration (PCL's
# kd-tree over FPFH lives inside global_registration.cc).
recon_add_module(stage_registration_3d
  SOURCES icp.cc global_registration.cc
  PUBLIC_DEPS stage_cloud_core recon_config recon_core Eigen3::Eigen
  PRIVATE_DEPS ${PCL_LIBRARIES} fmt::fmt)
target_include_directories(stage_registration_3d SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
target_compile_definitions(stage_registration_3d PRIVATE ${PCL_DEFINITIONS})

recon_add_module(stage_registration
  SOURCES registration_stage.cc register_2d.cc register_3d.cc imu_odometry.cc pair_vote.cc
  PUBLIC_DEPS stage_registration_core stage_registration_3d stage_features stage_imu recon_run_core
  PRIVATE_DEPS fmt::fmt)
