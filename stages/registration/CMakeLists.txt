recon_add_module(stage_registration_core
  SOURCES imu_prediction.cc matching.cc pose_refinement.cc rigid_ransac.cc
  PUBLIC_DEPS stage_features_core stage_decode recon_config recon_core Eigen3::Eigen
  PRIVATE_DEPS fmt::fmt)

# The 3D path: ICP (own Gauss-Newton, voxel-hash correspondences) and global registration (FLANN's
# kd-tree over FPFH, the one PCL uses, header-only; its index serialisation needs lz4).
recon_add_module(stage_registration_3d
  SOURCES icp.cc global_registration.cc
  PUBLIC_DEPS stage_cloud_core recon_config recon_core Eigen3::Eigen
  PRIVATE_DEPS fmt::fmt lz4 TBB::tbb)

recon_add_module(stage_registration
  SOURCES registration_stage.cc register_2d.cc register_3d.cc imu_odometry.cc pair_vote.cc
  PUBLIC_DEPS stage_registration_core stage_registration_3d stage_features stage_imu recon_stage
  PRIVATE_DEPS fmt::fmt)
