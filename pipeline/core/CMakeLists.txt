recon_add_module(recon_core
  SOURCES camera.cc edge.cc exr_io.cc fs.cc hash.cc image_io.cc log.cc text.cc trajectory_io.cc
  PUBLIC_DEPS Eigen3::Eigen opencv_core fmt::fmt nlohmann_json::nlohmann_json
  PRIVATE_DEPS PNG::PNG recon_turbojpeg OpenEXR::OpenEXR recon_xxhash zstd::libzstd_shared)
