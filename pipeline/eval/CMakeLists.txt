recon_add_module(recon_eval
  SOURCES edge_metrics.cc estimate_source.cc interpolate.cc map_frame.cc trajectory_metrics.cc metrics_report.cc
  PUBLIC_DEPS recon_core recon_config Eigen3::Eigen nlohmann_json::nlohmann_json
  PRIVATE_DEPS fmt::fmt)
