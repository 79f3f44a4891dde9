#include "stages/decode/sensor_presets.h"

namespace recon {
namespace {

// A 640x480 camera.
Intrinsics Make(double fx, double fy, double cx, double cy, std::array<double, 5> d) {
  return Intrinsics::Of(640, 480, fx, fy, cx, cy, d);
}

Eigen::Isometry3d Pose(const Eigen::Matrix3d& r, const Eigen::Vector3d& t) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::Quaterniond(r).normalized().toRotationMatrix();
  T.translation() = t;
  return T;
}

// Two-camera sensors: typical published calibrations, starting points only (every unit differs;
// configs/sensors/ has them as session.yaml templates to replace with one's own calibration).
SensorPreset KinectV2() {
  // Kinect for Xbox One: 1920x1080 colour, 512x424 time-of-flight depth in mm, ~5.2 cm apart along
  // x. Intrinsics as the device's factory parameters typically read out (libfreenect2, iai_kinect2).
  SensorPreset p{"kinect_v2", "Kinect v2 (typical values: replace with your calibration)",
                 Intrinsics::Of(1920, 1080, 1081.37, 1081.37, 959.5, 539.5, {0, 0, 0, 0, 0}), 1000};
  p.depth_intrinsics = Intrinsics::Of(512, 424, 365.456, 365.456, 254.878, 205.395, {0.0905, -0.2733, 0, 0, 0.0941});
  p.colour_from_depth = Pose(Eigen::Matrix3d::Identity(), Eigen::Vector3d(0.052, 0, 0));
  return p;
}

SensorPreset KinectV1Raw() {
  // Kinect v1 / PrimeSense without the driver's registration: RGB and IR cameras ~2.5 cm apart.
  // Values from N. Burrus' widely used Kinect calibration (RGB and IR intrinsics, IR-to-RGB pose).
  SensorPreset p{"kinect_v1_raw", "Kinect v1 / PrimeSense, unregistered depth (typical values: replace with yours)",
                 Make(529.215, 525.563, 328.942, 267.480, {0.2646, -0.8383, 0.0024, 0.0009, 0.9205}), 1000};
  p.depth_intrinsics = Intrinsics::Of(640, 480, 594.214, 591.040, 339.307, 242.739, {-0.2639, 0.9991, -0.00076, 0.00530, -1.0358});
  Eigen::Matrix3d r;
  r << 0.99984629, 0.00126354, -0.01748723, -0.00147791, 0.99992386, -0.01225138, 0.01747042, 0.01227534, 0.99977202;
  p.colour_from_depth = Pose(r, Eigen::Vector3d(0.019985, -0.000744, -0.010917));
  return p;
}

}  // namespace

const std::vector<SensorPreset>& SensorPresets() {
  // Values from the TUM RGB-D benchmark's calibration page (fr1, fr2: ROS default depth registration,
  // colour distortion as published; fr3 images are already undistorted), ICL-NUIM's TUM-format
  // release and Open3D's PrimeSense default.
  static const std::vector<SensorPreset> presets = {
      {"tum_fr1", "TUM RGB-D freiburg1 (Kinect)",
       Make(517.3, 516.5, 318.6, 255.3, {0.2624, -0.9531, -0.0054, 0.0026, 1.1633}), 5000},
      {"tum_fr2", "TUM RGB-D freiburg2 (Kinect)",
       Make(520.9, 521.0, 325.1, 249.7, {0.2312, -0.7849, -0.0033, -0.0001, 0.9172}), 5000},
      {"tum_fr3", "TUM RGB-D freiburg3 (Asus Xtion, undistorted)", Make(535.4, 539.2, 320.1, 247.6, {0, 0, 0, 0, 0}),
       5000},
      {"icl_nuim", "ICL-NUIM, TUM-compatible layout", Make(481.2, 480.0, 319.5, 239.5, {0, 0, 0, 0, 0}), 5000},
      {"primesense", "PrimeSense / Kinect v1 default (Open3D, Redwood)",
       Make(525.0, 525.0, 319.5, 239.5, {0, 0, 0, 0, 0}), 1000},
      KinectV2(),
      KinectV1Raw(),
  };
  return presets;
}

std::optional<SensorPreset> FindSensorPreset(const std::string& name) {
  for (const SensorPreset& p : SensorPresets())
    if (p.name == name) return p;
  return std::nullopt;
}

std::optional<SensorPreset> PresetFromFolderName(const std::string& folder) {
  if (folder.find("freiburg1") != std::string::npos) return FindSensorPreset("tum_fr1");
  if (folder.find("freiburg2") != std::string::npos) return FindSensorPreset("tum_fr2");
  if (folder.find("freiburg3") != std::string::npos) return FindSensorPreset("tum_fr3");
  if (folder.find("living_room") != std::string::npos || folder.find("office_room") != std::string::npos ||
      folder.find("icl_nuim") != std::string::npos || folder.find("icl-nuim") != std::string::npos)
    return FindSensorPreset("icl_nuim");
  return std::nullopt;
}

}  // namespace recon
