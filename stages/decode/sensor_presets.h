// Built-in camera presets (intrinsics, distortion, depth scale) for known sensors and datasets.
#pragma once

#include <Eigen/Geometry>

#include <optional>
#include <string>
#include <vector>

#include "pipeline/core/camera.h"

namespace recon {

struct SensorPreset {
  std::string name;        // as used in decode.sensor
  std::string description;
  Intrinsics intrinsics;
  double depth_scale;      // 16-bit units per metre
  // Two-camera sensors: the depth camera and its pose in the colour camera's frame (see SessionInfo).
  std::optional<Intrinsics> depth_intrinsics = std::nullopt;
  Eigen::Isometry3d colour_from_depth = Eigen::Isometry3d::Identity();
};

// All presets, in documentation order.
const std::vector<SensorPreset>& SensorPresets();
std::optional<SensorPreset> FindSensorPreset(const std::string& name);
// The preset a folder name implies ("rgbd_dataset_freiburg1_desk" -> tum_fr1), if any.
std::optional<SensorPreset> PresetFromFolderName(const std::string& folder);

}  // namespace recon
