// session.yaml: the optional description beside a session's data (camera, depth scale, IMU).
#pragma once

#include <Eigen/Geometry>

#include <filesystem>
#include <optional>
#include <string>

#include "pipeline/core/camera.h"

namespace recon {

struct SessionYaml {
  std::string format;                  // "tum" | "redwood" | empty (detect)
  std::optional<Intrinsics> camera;
  // A depth camera of its own (Kinect v2, raw Kinect v1, 7-Scenes): its intrinsics, and the pose of
  // the depth camera in the colour camera's frame (p_colour = colour_from_depth * p_depth, metres).
  // Both or neither.
  std::optional<Intrinsics> depth_camera;
  std::optional<Eigen::Isometry3d> colour_from_depth;
  double depth_scale = 0;              // 0 = not given
  std::string imu_file;                // relative path
  double imu_time_offset = 0;          // s, added to IMU timestamps
  Eigen::Isometry3d cam_from_imu = Eigen::Isometry3d::Identity();
  std::optional<Eigen::Vector3d> gravity;
  double gyro_noise = 0, accel_noise = 0;  // densities, informational
};

// Parses session.yaml; unknown keys and malformed values are InputErrors naming file:line and key.
SessionYaml ParseSessionYaml(const std::string& text, const std::string& source);

}  // namespace recon
