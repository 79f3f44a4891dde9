#include "stages/decode/session_yaml.h"

#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include <array>
#include <cmath>
#include <set>

#include "pipeline/core/error.h"

namespace recon {
namespace {

[[noreturn]] void Fail(const std::string& source, const YAML::Node& n, const std::string& key, const std::string& what) {
  const int line = n.Mark().line;
  throw InputError(line >= 0 ? fmt::format("{}:{}: {}: {}", source, line + 1, key, what)
                             : fmt::format("{}: {}: {}", source, key, what));
}

// A finite number: YAML's .inf and .nan are numbers to yaml-cpp, but no value of a session.yaml can be
// one (an infinite IMU time offset was accepted and put every sample out of range; found by fuzzing).
double Number(const std::string& source, const YAML::Node& n, const std::string& key) {
  double v = 0;
  try {
    if (!n.IsScalar()) Fail(source, n, key, "expected a number");
    v = n.as<double>();
  } catch (const YAML::Exception&) {
    Fail(source, n, key, "expected a number");
  }
  if (!std::isfinite(v)) Fail(source, n, key, "expected a finite number, not " + n.Scalar());
  return v;
}

// A text value (a file name, a format); a map or a list there is an error, not yaml-cpp's exception.
std::string Text(const std::string& source, const YAML::Node& n, const std::string& key) {
  if (!n.IsScalar()) Fail(source, n, key, "expected a single value");
  return n.Scalar();
}

void RejectUnknown(const std::string& source, const YAML::Node& map, const std::string& prefix,
                   const std::set<std::string>& known) {
  for (const auto& kv : map) {
    if (!kv.first.IsScalar()) Fail(source, kv.first, prefix + "?", "a key must be a plain name, not a map or a list");
    const std::string k = kv.first.Scalar();
    if (known.count(k) == 0) {
      std::string list;
      for (const std::string& s : known) list += (list.empty() ? "" : ", ") + s;
      Fail(source, kv.first, prefix + k, fmt::format("unknown key (known: {})", list));
    }
  }
}

// A whole number of pixels, checked before the conversion to int (1e20 does not fit one).
int Pixels(const std::string& source, const YAML::Node& n, const std::string& key) {
  const double v = Number(source, n, key);
  if (!(v >= 1 && v < 1 << 15) || v != std::floor(v))
    Fail(source, n, key, "expected a whole number of pixels, 1 to 32767");
  return static_cast<int>(v);
}

std::vector<double> Numbers(const std::string& source, const YAML::Node& n, const std::string& key, size_t count) {
  if (!n.IsSequence() || n.size() != count) Fail(source, n, key, fmt::format("expected a list of {} numbers", count));
  std::vector<double> out;
  for (const YAML::Node& e : n) out.push_back(Number(source, e, key));
  return out;
}

// A camera: section (camera: or depth_camera:).
Intrinsics Camera(const std::string& source, const YAML::Node& cam, const std::string& key) {
  if (!cam.IsMap()) Fail(source, cam, key, "expected a map {width, height, fx, fy, cx, cy, dist}");
  RejectUnknown(source, cam, key + ".", {"width", "height", "fx", "fy", "cx", "cy", "dist"});
  Intrinsics k;
  for (const char* req : {"width", "height", "fx", "fy", "cx", "cy"})
    if (!cam[req]) Fail(source, cam, key + "." + req, "missing");
  k.width = Pixels(source, cam["width"], key + ".width");
  k.height = Pixels(source, cam["height"], key + ".height");
  k.fx = Number(source, cam["fx"], key + ".fx");
  k.fy = Number(source, cam["fy"], key + ".fy");
  k.cx = Number(source, cam["cx"], key + ".cx");
  k.cy = Number(source, cam["cy"], key + ".cy");
  if (k.fx <= 0) Fail(source, cam["fx"], key + ".fx", "the focal length must be positive");
  if (k.fy <= 0) Fail(source, cam["fy"], key + ".fy", "the focal length must be positive");
  if (cam["dist"]) {
    const auto d = Numbers(source, cam["dist"], key + ".dist", 5);
    for (int i = 0; i < 5; ++i) k.dist[static_cast<size_t>(i)] = d[static_cast<size_t>(i)];
  }
  return k;
}

// depth_to_colour: {rotation: 9 numbers, row-major; translation: 3 numbers, metres}.
Eigen::Isometry3d Extrinsic(const std::string& source, const YAML::Node& n, const std::string& key) {
  if (!n.IsMap()) Fail(source, n, key, "expected a map {rotation: [9 numbers, row-major], translation: [x, y, z]}");
  RejectUnknown(source, n, key + ".", {"rotation", "translation"});
  for (const char* req : {"rotation", "translation"})
    if (!n[req]) Fail(source, n, key + "." + req, "missing");
  const auto r = Numbers(source, n["rotation"], key + ".rotation", 9);
  const auto t = Numbers(source, n["translation"], key + ".translation", 3);
  Eigen::Matrix3d R;
  for (int i = 0; i < 9; ++i) R(i / 3, i % 3) = r[static_cast<size_t>(i)];
  // Published calibrations give 4 to 6 decimals: allow their rounding, then make it exactly a rotation.
  const double off = (R * R.transpose() - Eigen::Matrix3d::Identity()).norm();
  if (off > 1e-3 || R.determinant() < 0)
    Fail(source, n["rotation"], key + ".rotation",
         fmt::format("not a rotation: the rows must be orthonormal with determinant +1 (|R R^T - I| = {:.3g})", off));
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::Quaterniond(R).normalized().toRotationMatrix();
  T.translation() = Eigen::Vector3d(t[0], t[1], t[2]);
  return T;
}

YAML::Node LoadYaml(const std::string& text, const std::string& source) {
  try {
    return YAML::Load(text);
  } catch (const YAML::Exception& e) {
    throw InputError(fmt::format("{}:{}: YAML syntax error: {}", source, e.mark.line + 1, e.msg));
  }
}

// A rigid transform from a 4x4 row-major list whose last row is 0 0 0 1.
Eigen::Isometry3d Matrix4(const std::string& source, const YAML::Node& n, const std::string& key) {
  const auto m = Numbers(source, n, key, 16);
  Eigen::Matrix4d T;
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) T(r, c) = m[static_cast<size_t>(r * 4 + c)];
  const Eigen::Matrix3d R = T.topLeftCorner<3, 3>();
  const double off = (R * R.transpose() - Eigen::Matrix3d::Identity()).norm();
  if (off > 1e-3 || R.determinant() < 0)
    Fail(source, n, key, fmt::format("the rotation part is not a rotation (|R R^T - I| = {:.3g})", off));
  if (std::abs(T(3, 0)) + std::abs(T(3, 1)) + std::abs(T(3, 2)) + std::abs(T(3, 3) - 1) > 1e-9)
    Fail(source, n, key, "the last row must be 0 0 0 1");
  Eigen::Isometry3d out = Eigen::Isometry3d::Identity();
  out.linear() = Eigen::Quaterniond(R).normalized().toRotationMatrix();
  out.translation() = T.topRightCorner<3, 1>();
  return out;
}

}  // namespace

StereoCalib ParseStereoCalib(const std::string& text, const std::string& source) {
  const YAML::Node root = LoadYaml(text, source);
  if (!root || !root.IsMap()) throw InputError(source + ": expected a map (left:, right:, right_from_left: or baseline:)");
  RejectUnknown(source, root, "", {"left", "right", "right_from_left", "baseline", "name", "notes"});
  if (!root["left"]) Fail(source, root, "left", "missing: the left camera {width, height, fx, fy, cx, cy, dist}");
  StereoCalib out;
  out.left = Camera(source, root["left"], "left");
  if (root["baseline"] && root["right_from_left"])
    Fail(source, root["baseline"], "baseline", "give either baseline: (a rectified pair) or right_from_left:, not both");
  if (root["baseline"]) {
    const double b = Number(source, root["baseline"], "baseline");
    if (!(b > 0)) Fail(source, root["baseline"], "baseline", fmt::format("must be positive (metres), not {}", b));
    out.right = root["right"] ? Camera(source, root["right"], "right") : out.left;
    out.right_from_left.translation() = Eigen::Vector3d(-b, 0, 0);
  } else if (root["right_from_left"]) {
    if (!root["right"]) Fail(source, root, "right", "missing: right_from_left needs the right camera's intrinsics");
    out.right = Camera(source, root["right"], "right");
    out.right_from_left = Extrinsic(source, root["right_from_left"], "right_from_left");
  } else {
    Fail(source, root, "right_from_left",
         "missing: give the right camera's pose (right_from_left: {rotation, translation}) or, for a rectified pair, "
         "baseline: in metres");
  }
  return out;
}

EurocSensor ParseEurocSensor(const std::string& text_in, const std::string& source, bool camera) {
  // OpenCV writes "%YAML:1.0", which is not a YAML directive: blank it (keeping the line numbers).
  std::string text = text_in;
  if (text.rfind("%YAML:", 0) == 0) text.replace(0, text.find('\n') == std::string::npos ? text.size() : text.find('\n'), "");
  const YAML::Node root = LoadYaml(text, source);
  if (!root || !root.IsMap()) throw InputError(source + ": expected a map (T_BS:, resolution:, intrinsics:, ...)");
  EurocSensor out;
  if (const YAML::Node t = root["T_BS"]) {
    if (!t.IsMap() || !t["data"]) Fail(source, t, "T_BS", "expected {cols: 4, rows: 4, data: [16 numbers]}");
    out.body_from_sensor = Matrix4(source, t["data"], "T_BS.data");
  } else {
    Fail(source, root, "T_BS", "missing: the sensor's pose in the body frame");
  }
  if (!camera) return out;
  if (root["camera_model"] && Text(source, root["camera_model"], "camera_model") != "pinhole")
    Fail(source, root["camera_model"], "camera_model",
         fmt::format("'{}' is not supported (only pinhole)", root["camera_model"].Scalar()));
  if (root["distortion_model"]) {
    const std::string m = Text(source, root["distortion_model"], "distortion_model");
    if (m != "radial-tangential" && m != "radtan" && m != "plumb_bob")
      Fail(source, root["distortion_model"], "distortion_model",
           fmt::format("'{}' is not supported (only radial-tangential)", m));
  }
  for (const char* req : {"resolution", "intrinsics"})
    if (!root[req]) Fail(source, root, req, "missing");
  const auto res = Numbers(source, root["resolution"], "resolution", 2);
  const auto k = Numbers(source, root["intrinsics"], "intrinsics", 4);
  for (int i = 0; i < 2; ++i)
    if (!(res[static_cast<size_t>(i)] >= 1 && res[static_cast<size_t>(i)] < 1 << 15) ||
        res[static_cast<size_t>(i)] != std::floor(res[static_cast<size_t>(i)]))
      Fail(source, root["resolution"], "resolution", "expected [width, height] in whole pixels, 1 to 32767");
  if (!(k[0] > 0 && k[1] > 0)) Fail(source, root["intrinsics"], "intrinsics", "the focal lengths must be positive");
  std::array<double, 5> dist{0, 0, 0, 0, 0};
  if (const YAML::Node d = root["distortion_coefficients"]) {
    if (!d.IsSequence() || (d.size() != 4 && d.size() != 5))
      Fail(source, d, "distortion_coefficients", "expected [k1, k2, p1, p2] (or with k3)");
    const auto v = Numbers(source, d, "distortion_coefficients", d.size());
    for (size_t i = 0; i < v.size(); ++i) dist[i] = v[i];
  }
  out.camera = Intrinsics::Of(static_cast<int>(res[0]), static_cast<int>(res[1]), k[0], k[1], k[2], k[3], dist);
  return out;
}

SessionYaml ParseSessionYaml(const std::string& text, const std::string& source) {
  YAML::Node root;
  try {
    root = YAML::Load(text);
  } catch (const YAML::Exception& e) {
    throw InputError(fmt::format("{}:{}: YAML syntax error: {}", source, e.mark.line + 1, e.msg));
  }
  SessionYaml out;
  if (!root || root.IsNull()) return out;
  if (!root.IsMap()) throw InputError(source + ": expected a map (format:, camera:, depth_scale:, imu:)");
  RejectUnknown(source, root, "",
                {"format", "camera", "depth_camera", "depth_to_colour", "depth_scale", "imu", "synth", "name", "notes"});
  if (root["format"]) {
    out.format = Text(source, root["format"], "format");
    if (out.format != "tum" && out.format != "redwood" && out.format != "7scenes" && out.format != "stereo" &&
        out.format != "euroc")
      Fail(source, root["format"], "format", "expected tum, redwood, 7scenes, stereo or euroc");
  }
  if (const YAML::Node cam = root["camera"]) out.camera = Camera(source, cam, "camera");
  if (const YAML::Node cam = root["depth_camera"]) out.depth_camera = Camera(source, cam, "depth_camera");
  if (const YAML::Node e = root["depth_to_colour"]) out.colour_from_depth = Extrinsic(source, e, "depth_to_colour");
  if (out.depth_camera && !out.colour_from_depth)
    Fail(source, root["depth_camera"], "depth_to_colour",
         "missing: a depth_camera needs the depth camera's pose in the colour camera's frame (rotation, translation)");
  if (out.colour_from_depth && !out.depth_camera)
    Fail(source, root["depth_to_colour"], "depth_camera", "missing: depth_to_colour needs the depth camera's intrinsics");
  if (root["depth_scale"]) {
    out.depth_scale = Number(source, root["depth_scale"], "depth_scale");
    if (out.depth_scale <= 0) Fail(source, root["depth_scale"], "depth_scale", "must be positive (units per metre)");
  }
  if (const YAML::Node imu = root["imu"]) {
    if (!imu.IsMap()) Fail(source, imu, "imu", "expected a map {file, time_offset, cam_from_imu, gravity}");
    RejectUnknown(source, imu, "imu.", {"file", "time_offset", "cam_from_imu", "gravity", "gyro_noise", "accel_noise"});
    if (!imu["file"]) Fail(source, imu, "imu.file", "missing");
    out.imu_file = Text(source, imu["file"], "imu.file");
    if (imu["time_offset"]) out.imu_time_offset = Number(source, imu["time_offset"], "imu.time_offset");
    if (imu["cam_from_imu"]) {
      const auto m = Numbers(source, imu["cam_from_imu"], "imu.cam_from_imu", 16);
      Eigen::Matrix4d T;
      for (int r = 0; r < 4; ++r)
        for (int c = 0; c < 4; ++c) T(r, c) = m[static_cast<size_t>(r * 4 + c)];
      const Eigen::Matrix3d R = T.topLeftCorner<3, 3>();
      if ((R * R.transpose() - Eigen::Matrix3d::Identity()).norm() > 1e-3 || R.determinant() < 0)
        Fail(source, imu["cam_from_imu"], "imu.cam_from_imu", "the rotation part is not a rotation");
      out.cam_from_imu.linear() = R;
      out.cam_from_imu.translation() = T.topRightCorner<3, 1>();
    }
    if (imu["gravity"]) {
      const auto g = Numbers(source, imu["gravity"], "imu.gravity", 3);
      out.gravity = Eigen::Vector3d(g[0], g[1], g[2]);
    }
    if (imu["gyro_noise"]) out.gyro_noise = Number(source, imu["gyro_noise"], "imu.gyro_noise");
    if (imu["accel_noise"]) out.accel_noise = Number(source, imu["accel_noise"], "imu.accel_noise");
  }
  return out;
}

}  // namespace recon
