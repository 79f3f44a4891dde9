# IMU: low-pass filtering, on-manifold preintegration, calibration from VO, trust voting.
recon_add_module(stage_imu
  SOURCES imu_filter.cc preintegration.cc imu_calibration.cc trust_vote.cc accel_alignment.cc
  PUBLIC_DEPS stage_decode recon_core recon_config Eigen3::Eigen nlohmann_json::nlohmann_json
  PRIVATE_DEPS fmt::fmt)
