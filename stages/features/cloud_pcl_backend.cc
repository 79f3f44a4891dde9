#include "stages/features/cloud_pcl_backend.h"

#include <dlfcn.h>

#include <filesystem>
#include <mutex>
#include <string>

#include "pipeline/core/error.h"

namespace recon::cloud {

const PclBackend& LoadPclBackend() {
  static std::once_flag once;
  static const PclBackend* backend = nullptr;
  static std::string error;
  std::call_once(once, [] {
    using Entry = const PclBackend* (*)();
    // Already in the process (linked in)?
    if (void* symbol = dlsym(RTLD_DEFAULT, "recon_pcl_backend_v1")) {
      backend = reinterpret_cast<Entry>(symbol)();
      return;
    }
    std::error_code ec;
    const std::filesystem::path exe = std::filesystem::read_symlink("/proc/self/exe", ec);
    const std::filesystem::path library = (ec ? std::filesystem::path(".") : exe.parent_path()) / "librecon_pcl.so";
    void* handle = dlopen(library.c_str(), RTLD_NOW | RTLD_LOCAL);
    if (!handle) {
      const char* why = dlerror();
      error = "cloud.backend 'pcl': cannot load " + library.string() + ": " + (why ? why : "unknown reason") +
              " (it is built beside the recon binary; cloud.backend 'recon' needs no library)";
      return;
    }
    void* symbol = dlsym(handle, "recon_pcl_backend_v1");
    if (!symbol) {
      error = "cloud.backend 'pcl': " + library.string() + " has no recon_pcl_backend_v1";
      return;
    }
    backend = reinterpret_cast<Entry>(symbol)();  // the handle stays open for the process's lifetime
  });
  if (!backend) throw IoError(error);
  return *backend;
}

}  // namespace recon::cloud
