// The PCL classes that the cloud steps reproduce, used as their reference by the tests and the
// benchmark (cloud_steps.h), and as cloud.backend 'pcl'. The only translation unit of the pipeline
// that includes PCL, built as its own shared library, librecon_pcl.so (cloud_pcl_backend.h).
#include <pcl/features/fpfh.h>
#include <pcl/features/normal_3d.h>
#include <pcl/filters/voxel_grid.h>
#include <pcl/point_types.h>
#include <pcl/search/kdtree.h>

#include <algorithm>
#include <limits>

#include "stages/features/cloud_pcl_backend.h"
#include "stages/features/cloud_steps.h"

namespace recon::cloud {

VoxelCloud DownsamplePcl(const cv::Mat& bgr, const cv::Mat& depth, const Intrinsics& K, const CloudOptions& options) {
  pcl::PointCloud<pcl::PointXYZI>::Ptr full(new pcl::PointCloud<pcl::PointXYZI>);
  const float min_d = static_cast<float>(options.min_depth), max_d = static_cast<float>(options.max_depth);
  const float inv_fx = static_cast<float>(1.0 / K.fx), inv_fy = static_cast<float>(1.0 / K.fy);
  for (int v = 0; v < depth.rows; v += options.pixel_stride) {
    for (int u = 0; u < depth.cols; u += options.pixel_stride) {
      const float z = depth.at<float>(v, u);
      if (!(z >= min_d && z <= max_d)) continue;
      const cv::Vec3b c = bgr.at<cv::Vec3b>(v, u);
      pcl::PointXYZI p;
      p.x = static_cast<float>(u - K.cx) * inv_fx * z;
      p.y = static_cast<float>(v - K.cy) * inv_fy * z;
      p.z = z;
      p.intensity = (0.114f * c[0] + 0.587f * c[1] + 0.299f * c[2]) * (1.0f / 255.0f);
      full->push_back(p);
    }
  }
  VoxelCloud out;
  if (full->empty()) return out;
  pcl::VoxelGrid<pcl::PointXYZI> grid;
  const float leaf = static_cast<float>(options.voxel_size);
  grid.setLeafSize(leaf, leaf, leaf);
  grid.setInputCloud(full);
  pcl::PointCloud<pcl::PointXYZI> voxels;
  grid.filter(voxels);
  for (const auto& p : voxels) {
    out.points.push_back(p.getVector3fMap());
    out.intensity.push_back(p.intensity);
  }
  return out;
}

namespace {

pcl::PointCloud<pcl::PointXYZ>::Ptr ToPcl(const std::vector<Eigen::Vector3f>& points) {
  pcl::PointCloud<pcl::PointXYZ>::Ptr out(new pcl::PointCloud<pcl::PointXYZ>);
  out->resize(points.size());
  for (size_t i = 0; i < points.size(); ++i) (*out)[i].getVector3fMap() = points[i];
  return out;
}

}  // namespace

std::vector<Eigen::Vector3f> EstimateNormalsPcl(const VoxelCloud& cloud, double radius) {
  pcl::NormalEstimation<pcl::PointXYZ, pcl::Normal> estimation;
  estimation.setInputCloud(ToPcl(cloud.points));
  estimation.setSearchMethod(pcl::search::KdTree<pcl::PointXYZ>::Ptr(new pcl::search::KdTree<pcl::PointXYZ>));
  estimation.setRadiusSearch(radius);
  estimation.setViewPoint(0, 0, 0);
  pcl::PointCloud<pcl::Normal> normals;
  estimation.compute(normals);
  std::vector<Eigen::Vector3f> out;
  for (const auto& n : normals) out.push_back(n.getNormalVector3fMap());
  return out;
}

std::vector<FpfhDescriptor> ComputeFpfhPcl(const VoxelCloud& cloud, const std::vector<Eigen::Vector3f>& normals,
                                           double radius) {
  std::vector<int> kept;
  std::vector<Eigen::Vector3f> points;
  pcl::PointCloud<pcl::Normal>::Ptr pcl_normals(new pcl::PointCloud<pcl::Normal>);
  for (size_t i = 0; i < normals.size(); ++i) {
    if (!normals[i].allFinite()) continue;
    kept.push_back(static_cast<int>(i));
    points.push_back(cloud.points[i]);
    pcl_normals->push_back(pcl::Normal(normals[i].x(), normals[i].y(), normals[i].z()));
  }
  std::vector<FpfhDescriptor> out(normals.size(), FpfhDescriptor{});
  if (kept.empty()) return out;
  pcl::FPFHEstimation<pcl::PointXYZ, pcl::Normal, pcl::FPFHSignature33> estimation;
  estimation.setInputCloud(ToPcl(points));
  estimation.setInputNormals(pcl_normals);
  estimation.setSearchMethod(pcl::search::KdTree<pcl::PointXYZ>::Ptr(new pcl::search::KdTree<pcl::PointXYZ>));
  estimation.setRadiusSearch(radius);
  pcl::PointCloud<pcl::FPFHSignature33> descriptors;
  estimation.compute(descriptors);
  for (size_t k = 0; k < kept.size(); ++k) {
    const float* h = descriptors[k].histogram;
    std::copy(h, h + kFpfhSize, out[kept[k]].begin());
  }
  return out;
}

}  // namespace recon::cloud

extern "C" const recon::cloud::PclBackend* recon_pcl_backend_v1() {
  static const recon::cloud::PclBackend backend{&recon::cloud::DownsamplePcl, &recon::cloud::EstimateNormalsPcl,
                                                &recon::cloud::ComputeFpfhPcl};
  return &backend;
}
