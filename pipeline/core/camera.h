// Pinhole camera with Brown-Conrady distortion (k1 k2 p1 p2 k3), and pose conventions.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <array>
#include <string>

namespace recon {

// Pinhole intrinsics of the colour camera (depth is registered to it), in pixels.
struct Intrinsics {
  int width = 640;
  int height = 480;
  double fx = 525.0;
  double fy = 525.0;
  double cx = 319.5;
  double cy = 239.5;
  std::array<double, 5> dist{0, 0, 0, 0, 0};  // k1 k2 p1 p2 k3 (OpenCV order)

  bool HasDistortion() const {
    for (double d : dist)
      if (d != 0.0) return true;
    return false;
  }
  // Projects a point in the camera frame (z > 0) to pixel coordinates, ignoring distortion.
  Eigen::Vector2d Project(const Eigen::Vector3d& p) const {
    return {fx * p.x() / p.z() + cx, fy * p.y() / p.z() + cy};
  }
  // Back-projects pixel (u, v) at depth z (metres) into the camera frame.
  Eigen::Vector3d Backproject(double u, double v, double z) const {
    return {(u - cx) * z / fx, (v - cy) * z / fy, z};
  }
  // Same intrinsics with the distortion removed (what undistorted images use).
  Intrinsics Undistorted() const {
    Intrinsics out = *this;
    out.dist = {0, 0, 0, 0, 0};
    return out;
  }
  std::string ToString() const;
  // Every field with all its digits ("WxH;fx;fy;cx;cy;k1;k2;p1;p2;k3"), for cache keys.
  std::string KeyText() const;

  // A camera from its size, focal lengths, principal point and (optional) distortion.
  static Intrinsics Of(int width, int height, double fx, double fy, double cx, double cy,
                       std::array<double, 5> dist = {0, 0, 0, 0, 0}) {
    Intrinsics k;
    k.width = width;
    k.height = height;
    k.fx = fx;
    k.fy = fy;
    k.cx = cx;
    k.cy = cy;
    k.dist = dist;
    return k;
  }
};

// A pose with its timestamp: world_from_cam maps camera coordinates into the world.
struct StampedPose {
  double t = 0.0;  // seconds
  Eigen::Isometry3d world_from_cam = Eigen::Isometry3d::Identity();
};

}  // namespace recon
