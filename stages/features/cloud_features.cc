// A keyframe's 3D features: the options, the composition of the steps in cloud_steps.h, and the
// steps other than the neighbour search and FPFH (those are in cloud_fpfh.cc): voxel grid, normals
// and colour gradients.
#include "stages/features/cloud_features.h"

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <stdexcept>

#include "stages/features/cloud_grid.h"
#include "stages/features/cloud_pcl_backend.h"
#include "stages/features/cloud_steps.h"

namespace recon {

void CloudOptions::Describe(OptionVisitor& v) {
  v.Field("every", &every, Range(1, 1000).Doc("3D features for every k-th frame, frames"));
  v.Field("voxel_size", &voxel_size, Range(1e-3, 1).Doc("voxel grid leaf size, m"));
  v.Field("normal_radius", &normal_radius, Range(1e-3, 1).Doc("neighbourhood of normals and colour gradients, m"));
  v.Field("fpfh_radius", &fpfh_radius, Range(1e-3, 1).Doc("neighbourhood of FPFH, m"));
  v.Field("min_depth", &min_depth, Range(0, 1000).Doc("nearer depth is not used, m"));
  v.Field("fpfh", &fpfh,
          OneOf({"on_demand", "always"}).Doc("FPFH when global registration needs them, or in every cloud"));
  v.Field("max_depth", &max_depth,
          Range(0, 1000).Doc("farther depth is not used, m (its range-growing warp biases ICP, docs/registration.md)"));
  v.Field("pixel_stride", &pixel_stride, Range(1, 16).Doc("use every n-th pixel in x and y, px"));
  v.Field("backend", &backend,
          OneOf({"recon", "pcl"}).Doc("recon: our single-search steps (~15x faster); pcl: PCL's classes"));
}

void CloudOptions::Check() const {
  CheckSpecs(*this);
  if (!(max_depth > min_depth)) throw OptionError("max_depth", "must be greater than min_depth (m)");
}

namespace cloud {
namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

// One voxel's running sums; double so that the mean does not depend on the pixel count.
struct VoxelSum {
  double x = 0, y = 0, z = 0, intensity = 0;
  int count = 0;
};

}  // namespace

VoxelCloud Downsample(const cv::Mat& bgr, const cv::Mat& depth, const Intrinsics& K, const CloudOptions& options) {
  // The cells and the averaging of pcl::VoxelGrid (cell = floor(x / leaf) per axis), but summed
  // per pixel into a hash of cells instead of sorting every pixel's cell index. Back-projection as
  // Intrinsics::Backproject, in float.
  const int stride = options.pixel_stride;
  const float min_d = static_cast<float>(options.min_depth), max_d = static_cast<float>(options.max_depth);
  const float inv_leaf = static_cast<float>(1.0 / options.voxel_size);
  const float inv_fx = static_cast<float>(1.0 / K.fx), inv_fy = static_cast<float>(1.0 / K.fy);
  std::vector<VoxelSum> sums;
  CellTable table;
  for (int v = 0; v < depth.rows; v += stride) {
    const float* d_row = depth.ptr<float>(v);
    const uint8_t* c_row = bgr.ptr<uint8_t>(v);
    const float ry = static_cast<float>(v - K.cy) * inv_fy;
    uint64_t last_key = kNoCell;
    int last_slot = -1;
    for (int u = 0; u < depth.cols; u += stride) {
      const float z = d_row[u];
      if (!(z >= min_d && z <= max_d)) continue;  // also rejects NaN
      const float x = static_cast<float>(u - K.cx) * inv_fx * z, y = ry * z;
      const int64_t cx = CellOf(x, inv_leaf), cy = CellOf(y, inv_leaf), cz = CellOf(z, inv_leaf);
      if (!InCellRange(cx) || !InCellRange(cy) || !InCellRange(cz)) continue;  // > 2^20 voxels off axis
      const uint64_t key = PackCell(cx, cy, cz);
      // Consecutive pixels mostly share a voxel: skip the hash lookup then.
      if (key != last_key) {
        last_slot = table.FindOrInsert(key, static_cast<int>(sums.size()));
        if (last_slot == static_cast<int>(sums.size())) sums.emplace_back();
        last_key = key;
      }
      const uint8_t* c = c_row + 3 * u;
      VoxelSum& s = sums[last_slot];
      s.x += x, s.y += y, s.z += z;
      s.intensity += (0.114f * c[0] + 0.587f * c[1] + 0.299f * c[2]) * (1.0f / 255.0f);
      ++s.count;
    }
  }
  VoxelCloud out;
  out.points.reserve(sums.size());
  out.intensity.reserve(sums.size());
  for (const VoxelSum& s : sums) {
    const double inv = 1.0 / s.count;
    out.points.emplace_back(static_cast<float>(s.x * inv), static_cast<float>(s.y * inv), static_cast<float>(s.z * inv));
    out.intensity.push_back(std::clamp(static_cast<float>(s.intensity * inv), 0.0f, 1.0f));
  }
  return out;
}

std::vector<Eigen::Vector3f> EstimateNormals(const VoxelCloud& cloud, const Neighbours& nb, double radius) {
  // pcl::NormalEstimation: the eigenvector of the smallest eigenvalue of the neighbourhood's
  // covariance (the point included). The moments are summed pair by pair at both ends, relative
  // to the point (d = q - p, in double), so that the covariance about the mean stays exact.
  struct Moments {
    double s[3] = {0, 0, 0};              // sum of d
    double ss[6] = {0, 0, 0, 0, 0, 0};    // sum of d d^T: xx xy xz yy yz zz
    int count = 1;                        // the point itself (d = 0)
  };
  const size_t n = cloud.points.size();
  std::vector<Moments> moments(n);
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d p = cloud.points[i].cast<double>();
    for (int k = nb.begin[i], last = nb.EndWithin(i, radius); k < last; ++k) {
      const size_t j = static_cast<size_t>(nb.other[k]);
      const Eigen::Vector3d d = cloud.points[j].cast<double>() - p;
      const double dd[6] = {d.x() * d.x(), d.x() * d.y(), d.x() * d.z(), d.y() * d.y(), d.y() * d.z(), d.z() * d.z()};
      Moments& a = moments[i];
      Moments& b = moments[j];
      for (int c = 0; c < 3; ++c) a.s[c] += d[c], b.s[c] -= d[c];
      for (int c = 0; c < 6; ++c) a.ss[c] += dd[c], b.ss[c] += dd[c];
      ++a.count, ++b.count;
    }
  }
  std::vector<Eigen::Vector3f> normals(n, Eigen::Vector3f::Constant(kNaN));
  for (size_t i = 0; i < n; ++i) {
    const Moments& m = moments[i];
    if (m.count < 3) continue;  // as pcl::NormalEstimation
    const Eigen::Vector3d mean = Eigen::Vector3d(m.s[0], m.s[1], m.s[2]) / m.count;
    Eigen::Matrix3d cov;
    cov << m.ss[0], m.ss[1], m.ss[2], m.ss[1], m.ss[3], m.ss[4], m.ss[2], m.ss[4], m.ss[5];
    cov = cov / m.count - mean * mean.transpose();
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eigen;
    eigen.computeDirect(cov);
    Eigen::Vector3d normal = eigen.eigenvectors().col(0);
    if (!normal.allFinite() || normal.squaredNorm() < 0.5) continue;
    normal.normalize();
    // pcl::flipNormalTowardsViewpoint with the viewpoint at the origin.
    if (normal.dot(cloud.points[i].cast<double>()) > 0) normal = -normal;
    normals[i] = normal.cast<float>();
  }
  return normals;
}

std::vector<int> UsablePoints(const std::vector<Eigen::Vector3f>& normals, const std::vector<FpfhDescriptor>& fpfh) {
  std::vector<int> usable;
  for (size_t i = 0; i < normals.size(); ++i)
    if (normals[i].allFinite() && IsUsableFpfh(fpfh[i])) usable.push_back(static_cast<int>(i));
  return usable;
}

std::vector<Eigen::Vector3f> ComputeColourGradients(const VoxelCloud& cloud, const std::vector<Eigen::Vector3f>& normals,
                                                    const Neighbours& nb, double radius,
                                                    const std::vector<int>& which) {
  // Park, Zhou & Koltun 2017, eq. 10: d_p minimises sum_q (C(p) + d_p . (q' - p) - C(q))^2 over
  // the neighbours q, q' the projection of q on p's tangent plane, subject to d_p . n_p = 0.
  // Solved in a basis (t1, t2) of the tangent plane, which makes the constraint exact (Open3D adds
  // it as a weighted row instead); there (q' - p) . t = (q - p) . t. The normal equations are
  // summed pair by pair at both ends: with d = q - p and dc = C(q) - C(p), the row of p is
  // a = (d . t1_p, d . t2_p), and that of q is -(d . t1_q, d . t2_q) with -dc, whose products
  // with each other are those of (d . t1_q, d . t2_q) and dc.
  struct Normal2 {
    double xx = 0, xy = 0, yy = 0, bx = 0, by = 0;  // A^T A and A^T b
    int count = 1;                                  // the point itself
  };
  const size_t n = cloud.points.size();
  std::vector<Eigen::Vector3d> t1(n), t2(n);
  std::vector<char> has_normal(n);
  for (size_t i = 0; i < n; ++i) {
    has_normal[i] = normals[i].allFinite();
    if (!has_normal[i]) continue;
    const Eigen::Vector3d nd = normals[i].cast<double>();
    t1[i] = nd.unitOrthogonal();
    t2[i] = nd.cross(t1[i]);
  }
  std::vector<Normal2> eq(n);
  const auto add = [](Normal2* e, double ax, double ay, double dc) {
    e->xx += ax * ax, e->xy += ax * ay, e->yy += ay * ay, e->bx += ax * dc, e->by += ay * dc;
    ++e->count;
  };
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d p = cloud.points[i].cast<double>();
    for (int k = nb.begin[i], last = nb.EndWithin(i, radius); k < last; ++k) {
      const size_t j = static_cast<size_t>(nb.other[k]);
      const Eigen::Vector3d d = cloud.points[j].cast<double>() - p;
      const double dc = static_cast<double>(cloud.intensity[j]) - cloud.intensity[i];
      if (has_normal[i]) add(&eq[i], d.dot(t1[i]), d.dot(t2[i]), dc);
      if (has_normal[j]) add(&eq[j], d.dot(t1[j]), d.dot(t2[j]), dc);
    }
  }
  std::vector<Eigen::Vector3f> gradients;
  gradients.reserve(which.size());
  for (const int i : which) {
    const Normal2& e = eq[i];
    // Collinear or too small neighbourhoods leave the gradient undetermined: zero, as Open3D.
    const double det = e.xx * e.yy - e.xy * e.xy, trace = e.xx + e.yy;
    if (!has_normal[i] || e.count < 3 || !(det > 1e-6 * trace * trace)) {
      gradients.push_back(Eigen::Vector3f::Zero());
      continue;
    }
    const double gx = (e.yy * e.bx - e.xy * e.by) / det, gy = (e.xx * e.by - e.xy * e.bx) / det;
    gradients.push_back((gx * t1[i] + gy * t2[i]).cast<float>());
  }
  return gradients;
}

}  // namespace cloud

CloudFeatures ComputeCloudFeatures(const cv::Mat& bgr, const cv::Mat& depth_m, const Intrinsics& K,
                                   const CloudOptions& options) {
  options.Check();
  CloudFeatures out;
  out.voxel_size = options.voxel_size;
  if (depth_m.empty()) return out;
  if (depth_m.type() != CV_32FC1) throw std::invalid_argument("ComputeCloudFeatures: depth must be CV_32FC1 (m)");
  if (bgr.type() != CV_8UC3 || bgr.size() != depth_m.size())
    throw std::invalid_argument("ComputeCloudFeatures: colour must be 8-bit BGR of the depth's size");

  const bool pcl = options.backend == "pcl";
  const cloud::PclBackend* backend = pcl ? &cloud::LoadPclBackend() : nullptr;
  const cloud::VoxelCloud voxels =
      pcl ? backend->downsample(bgr, depth_m, K, options) : cloud::Downsample(bgr, depth_m, K, options);
  // The PCL backend is the reference: it always computes them.
  const bool with_fpfh = pcl || options.fpfh == "always";
  out.fpfh_radius = options.fpfh_radius;
  const cloud::Neighbours nb =
      cloud::FindNeighbours(voxels, options.normal_radius, with_fpfh ? options.fpfh_radius : options.normal_radius);
  const std::vector<Eigen::Vector3f> normals = pcl ? backend->normals(voxels, options.normal_radius)
                                                   : cloud::EstimateNormals(voxels, nb, options.normal_radius);
  std::vector<FpfhDescriptor> fpfh;
  std::vector<int> usable;
  if (with_fpfh) {
    fpfh = pcl ? backend->fpfh(voxels, normals, options.fpfh_radius)
               : cloud::ComputeFpfh(voxels, normals, nb, options.fpfh_radius);
    usable = cloud::UsablePoints(normals, fpfh);
  } else {
    for (size_t i = 0; i < normals.size(); ++i)
      if (normals[i].allFinite()) usable.push_back(static_cast<int>(i));
  }
  out.colour_gradient = cloud::ComputeColourGradients(voxels, normals, nb, options.normal_radius, usable);
  out.points.reserve(usable.size());
  for (const int i : usable) {
    out.points.push_back(voxels.points[i]);
    out.normals.push_back(normals[i]);
    out.intensity.push_back(voxels.intensity[i]);
    if (with_fpfh) out.fpfh.push_back(fpfh[i]);
  }
  return out;
}

bool IsUsableFpfh(const FpfhDescriptor& h) {
  float sum = 0;
  bool finite = true;
  for (float v : h) {
    finite = finite && std::isfinite(v);
    sum += v;
  }
  return finite && sum > 0;
}

void EnsureFpfh(CloudFeatures* cloud) {
  if (cloud->has_fpfh() || !(cloud->fpfh_radius > 0) || cloud->normals.size() != cloud->size()) return;
  cloud::VoxelCloud voxels;
  voxels.points = cloud->points;
  voxels.intensity = cloud->intensity;
  const cloud::Neighbours nb = cloud::FindNeighbours(voxels, cloud->fpfh_radius, cloud->fpfh_radius);
  cloud->fpfh = cloud::ComputeFpfh(voxels, cloud->normals, nb, cloud->fpfh_radius);
}

}  // namespace recon
