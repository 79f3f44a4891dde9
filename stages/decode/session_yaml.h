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

// A stereo session's calib.yaml: the two cameras and the right camera's pose, or one camera and a
// baseline for a pair rectified already.
//   left:  {width, height, fx, fy, cx, cy, dist: [k1, k2, p1, p2, k3]}
//   right: {...}                                   (optional with baseline:, then the left camera's)
//   right_from_left: {rotation: [9, row-major], translation: [x, y, z]}   p_right = T p_left, m
//   baseline: 0.12                                 (m; instead of right_from_left: a rectified pair)
struct StereoCalib {
  Intrinsics left, right;
  Eigen::Isometry3d right_from_left = Eigen::Isometry3d::Identity();
};
StereoCalib ParseStereoCalib(const std::string& text, const std::string& source);

// An EuRoC / ASL sensor.yaml: T_BS (the sensor's pose in the body frame, p_body = T_BS p_sensor) and,
// for a camera (camera = true), resolution, intrinsics [fu, fv, cu, cv] and radial-tangential
// distortion_coefficients [k1, k2, p1, p2]. OpenCV's "%YAML:1.0" first line is accepted.
struct EurocSensor {
  Intrinsics camera;
  Eigen::Isometry3d body_from_sensor = Eigen::Isometry3d::Identity();
};
EurocSensor ParseEurocSensor(const std::string& text, const std::string& source, bool camera);

// Parses session.yaml; unknown keys and malformed values are InputErrors naming file:line and key.
SessionYaml ParseSessionYaml(const std::string& text, const std::string& source);

}  // namespace recon
