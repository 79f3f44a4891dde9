// The PCL backend of the cloud steps (cloud.backend: pcl) lives in its own shared library,
// librecon_pcl.so (cloud_pcl_reference.cc), beside the recon binary. It is loaded on first use:
// linking PCL into every process cost ~55 ms of dynamic relocation at each start (libpcl_features
// alone has ~117,000 relocations), which is most of a warm re-run's start-up, for a backend that
// only the reference tests and users who ask for it run.
#pragma once

#include <string>
#include <vector>

#include "stages/features/cloud_steps.h"

namespace recon::cloud {

struct PclBackend {
  VoxelCloud (*downsample)(const cv::Mat& bgr, const cv::Mat& depth_m, const Intrinsics& K, const CloudOptions& options);
  std::vector<Eigen::Vector3f> (*normals)(const VoxelCloud& cloud, double radius);
  std::vector<FpfhDescriptor> (*fpfh)(const VoxelCloud& cloud, const std::vector<Eigen::Vector3f>& normals,
                                      double radius);
};

// The backend: the one linked into this process (the tests link librecon_pcl.so), else
// librecon_pcl.so loaded from the directory of the running executable. Throws IoError (exit code 4)
// naming the library and the loader's reason when it cannot be loaded.
const PclBackend& LoadPclBackend();

}  // namespace recon::cloud

// The library's entry point (C linkage, so that it can be looked up by name).
extern "C" const recon::cloud::PclBackend* recon_pcl_backend_v1();
