# The pure algorithm is its own library, so that it (and its tests) build without the runner and
# the decode stage; stage_depth_filter adds the cached-runner adapter (depth_filter_stage.cc).
recon_add_module(stage_depth_filter_core
  SOURCES depth_filter.cc
  PUBLIC_DEPS recon_config opencv_core
  PRIVATE_DEPS TBB::tbb)

recon_add_module(stage_depth_filter
  SOURCES depth_filter_stage.cc
  PUBLIC_DEPS stage_depth_filter_core recon_stage stage_decode opencv_core
  PRIVATE_DEPS recon_core fmt::fmt)
