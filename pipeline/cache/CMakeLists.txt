recon_add_module(recon_cache
  SOURCES cache.cc lease.cc
  PUBLIC_DEPS recon_core nlohmann_json::nlohmann_json)
