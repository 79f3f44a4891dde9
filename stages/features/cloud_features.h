// The 3D features of a keyframe: the filtered depth back-projected into a coloured cloud, voxel-
// downsampled, with normals, per-point intensity gradients on the tangent plane (for coloured ICP,
// Park, Zhou & Koltun, ICCV 2017) and FPFH descriptors (Rusu, Blodow & Beetz, ICRA 2009).
// The steps compute what pcl::VoxelGrid, pcl::NormalEstimation and pcl::FPFHEstimation compute: with
// backend "pcl" those classes do it (cloud_pcl_reference.cc, the only PCL code); with "recon" (the
// default) our own steps share one neighbour search, about 15x faster on teddy frames (PCL's FPFH
// alone takes ~190-360 ms for 12k points, over the 150 ms budget), and tests hold them to PCL's
// results. This header speaks Eigen.
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include <string>
#include <vector>

#include "pipeline/config/options.h"
#include "pipeline/core/camera.h"
#include "pipeline/core/cloud_blob.h"  // CloudFeatures, FpfhDescriptor and the cache blob

namespace recon {

// Options of the 3D features (YAML section "cloud").
struct CloudOptions {
  int every = 1;                // 3D features for every k-th frame (1 = every frame)
  double voxel_size = 0.02;     // m, voxel grid leaf size
  double normal_radius = 0.05;  // m, neighbourhood of the normal estimate (and of the colour gradient)
  double fpfh_radius = 0.10;    // m, neighbourhood of FPFH (about 5 voxels)
  double min_depth = 0.1;       // m, nearer depth is not used
  double max_depth = 1.8;       // m, farther depth is not used (Kinect noise and distortion grow with z^2)
  int pixel_stride = 1;         // use every n-th pixel in x and y before the voxel grid (speed)
  std::string backend = "recon";  // recon (own steps, PCL's definitions) | pcl (PCL's classes)
  std::string fpfh = "on_demand";  // on_demand (EnsureFpfh when global registration needs them) | always

  void Describe(OptionVisitor& v);
  void Check() const;  // throws OptionError(field, message)
};

// Builds a keyframe's cloud from a BGR image and its filtered depth (CV_32FC1, metres, 0 invalid),
// with the undistorted intrinsics K. Points whose normal (or, with cloud.fpfh "always", FPFH) cannot
// be estimated (too few neighbours) are dropped. With "on_demand" (the default) the cloud has no FPFH:
// only global registration reads them, and the chain rarely needs it, while they took half of the
// stage's time and three quarters of its cache. Deterministic; single-threaded (frames run in parallel).
CloudFeatures ComputeCloudFeatures(const cv::Mat& bgr, const cv::Mat& depth_m, const Intrinsics& K,
                                   const CloudOptions& options);

// Whether a histogram is usable for matching: finite, and not all zero (a point without neighbours).
bool IsUsableFpfh(const FpfhDescriptor& h);

// Computes the FPFH of a cloud built without them, over its own points at cloud->fpfh_radius (the
// same definition; its neighbourhoods lack only the voxels the cloud dropped for having no normal).
// Points with an all-zero histogram (no neighbour) stay, and global registration skips them. No-op
// when the cloud has its FPFH, or has no radius or normals to compute them from.
void EnsureFpfh(CloudFeatures* cloud);

}  // namespace recon
