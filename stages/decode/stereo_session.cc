#include "stages/decode/stereo_session.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "pipeline/core/association.h"
#include "pipeline/core/error.h"
#include "pipeline/core/fs.h"
#include "pipeline/core/text.h"
#include "pipeline/core/trajectory_io.h"
#include "stages/decode/imu_reader.h"
#include "stages/decode/session_yaml.h"

namespace recon {
namespace {

bool IsImage(const fs::path& p) {
  std::string e = p.extension().string();
  std::transform(e.begin(), e.end(), e.begin(), [](unsigned char c) { return std::tolower(c); });
  return e == ".png" || e == ".jpg" || e == ".jpeg";
}

std::vector<std::string> SortedImages(const fs::path& dir) {
  std::vector<std::string> out;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.is_regular_file() && IsImage(e.path())) out.push_back(e.path().filename().string());
  std::sort(out.begin(), out.end());
  return out;
}

// The mav0 folder of an EuRoC recording given as the recording's folder or as mav0 itself.
fs::path Mav0(const fs::path& dir) { return fs::is_directory(dir / "mav0") ? dir / "mav0" : dir; }

struct CsvFrame {
  double t;
  std::string file;
  int line;
};

// An EuRoC camera list, data.csv: "timestamp [ns],filename" per line, sorted by time.
std::vector<CsvFrame> ReadCameraCsv(const fs::path& file) {
  const std::string name = file.string();
  std::vector<CsvFrame> out;
  long long last = -1;
  int last_line = 0;
  ForEachDataLine(ReadInputFile(file), [&](int line, const std::vector<std::string_view>& f) {
    if (f.size() != 2)
      throw InputError(fmt::format("{}:{}: expected 'timestamp [ns],filename', found {} field(s)", name, line, f.size()));
    long long ns = 0;
    if (!ParseInt(f[0], &ns) || ns < 0)
      throw InputError(fmt::format("{}:{}: '{}' is not a timestamp in nanoseconds", name, line, std::string(f[0])));
    if (ns <= last)
      throw InputError(fmt::format("{}:{}: timestamp {} is not after line {}'s; the list must be sorted and unique", name,
                                   line, ns, last_line));
    last = ns;
    last_line = line;
    out.push_back({static_cast<double>(ns) * 1e-9, std::string(f[1]), line});
  });
  if (out.empty()) throw InputError(name + ": lists no images");
  return out;
}

// EuRoC's state_groundtruth_estimate0/data.csv: t [ns], p xyz, q wxyz, then velocities and biases.
std::vector<StampedPose> ReadEurocGroundTruth(const fs::path& file) {
  const std::string name = file.string();
  std::vector<StampedPose> out;
  ForEachDataLine(ReadInputFile(file), [&](int line, const std::vector<std::string_view>& f) {
    if (f.size() < 8)
      throw InputError(fmt::format("{}:{}: expected at least 8 values 't [ns], px, py, pz, qw, qx, qy, qz', found {}",
                                   name, line, f.size()));
    double v[8];
    for (int k = 0; k < 8; ++k) v[k] = ParseDoubleField(f[static_cast<size_t>(k)], name, line);
    const Eigen::Quaterniond q(v[4], v[5], v[6], v[7]);
    if (!(std::abs(q.norm() - 1) < 1e-2))
      throw InputError(fmt::format("{}:{}: the quaternion (w x y z) has norm {:.4f}, not 1", name, line, q.norm()));
    StampedPose p;
    p.t = v[0] * 1e-9;
    p.world_from_cam = Eigen::Isometry3d::Identity();
    p.world_from_cam.linear() = q.normalized().toRotationMatrix();
    p.world_from_cam.translation() = Eigen::Vector3d(v[1], v[2], v[3]);
    if (!out.empty() && p.t <= out.back().t)
      throw InputError(fmt::format("{}:{}: timestamp is not after the previous line's", name, line));
    out.push_back(p);
  });
  return out;
}

// A TUM trajectory beside mav0/: groundtruth.txt, else the one *.tum / *.txt file there.
std::optional<fs::path> FindTumBeside(const fs::path& folder) {
  if (fs::is_regular_file(folder / "groundtruth.txt")) return folder / "groundtruth.txt";
  std::vector<fs::path> found;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(folder, ec)) {
    const std::string ext = e.path().extension().string();
    if (e.is_regular_file() && (ext == ".tum" || ext == ".txt") && e.path().filename() != "PROVENANCE.txt" &&
        e.path().filename() != "README.txt")
      found.push_back(e.path());
  }
  if (found.size() == 1) return found.front();
  return std::nullopt;
}

void ReadEuroc(const fs::path& dir, const DecodeOptions& opts, SessionInfo* s, std::vector<FrameRecord>* frames) {
  const fs::path mav0 = Mav0(dir);
  const fs::path rel = fs::relative(mav0, dir);  // "mav0" or "."
  auto relpath = [&](const std::string& p) { return (rel / p).lexically_normal().string(); };
  for (const char* cam : {"cam0", "cam1"})
    for (const char* file : {"data.csv", "sensor.yaml"})
      if (!fs::is_regular_file(mav0 / cam / file))
        throw InputError(fmt::format("{}: file missing (an EuRoC / ASL stereo recording needs cam0/ and cam1/, each with "
                                     "data.csv, sensor.yaml and data/)",
                                     (mav0 / cam / file).string()));
  const EurocSensor c0 = ParseEurocSensor(ReadInputFile(mav0 / "cam0/sensor.yaml"), (mav0 / "cam0/sensor.yaml").string(), true);
  const EurocSensor c1 = ParseEurocSensor(ReadInputFile(mav0 / "cam1/sensor.yaml"), (mav0 / "cam1/sensor.yaml").string(), true);
  // p_cam1 = T_BS1^-1 T_BS0 p_cam0.
  const Eigen::Isometry3d right_from_left = c1.body_from_sensor.inverse() * c0.body_from_sensor;
  s->stereo = MakeStereoRig(c0.camera, c1.camera, right_from_left, (mav0 / "cam1/sensor.yaml").string() + ": T_BS");
  s->stereo_calibration = relpath("cam0/sensor.yaml") + " + " + relpath("cam1/sensor.yaml");

  const auto left = ReadCameraCsv(mav0 / "cam0/data.csv");
  const auto right = ReadCameraCsv(mav0 / "cam1/data.csv");
  s->rgb_listed = left.size();
  s->depth_listed = right.size();
  std::vector<double> ta, tb;
  for (const auto& e : left) ta.push_back(e.t);
  for (const auto& e : right) tb.push_back(e.t);
  for (const auto& [i, j] : AssociateByTime(ta, tb, opts.max_dt)) {
    FrameRecord f;
    f.t = left[i].t;
    f.rgb = relpath("cam0/data/" + left[i].file);
    f.rgb_line = fmt::format("cam0/data.csv:{}", left[i].line);
    f.t_depth = right[j].t;
    f.right = relpath("cam1/data/" + right[j].file);
    f.right_line = fmt::format("cam1/data.csv:{}", right[j].line);
    frames->push_back(std::move(f));
  }

  // The IMU, when there is one: imu0/data.csv (t [ns], gyro, accel) in the IMU's frame.
  if (fs::is_regular_file(mav0 / "imu0/data.csv")) {
    const ImuData imu = ReadImuFile(mav0 / "imu0/data.csv", 0, 1e-9);
    if (!imu.has_gyro) throw InputError((mav0 / "imu0/data.csv").string() + ": expected 7 values per line (t, gyro, accel)");
    Eigen::Isometry3d body_from_imu = Eigen::Isometry3d::Identity();
    if (fs::is_regular_file(mav0 / "imu0/sensor.yaml"))
      body_from_imu = ParseEurocSensor(ReadInputFile(mav0 / "imu0/sensor.yaml"), (mav0 / "imu0/sensor.yaml").string(), false)
                          .body_from_sensor;
    s->imu = imu.samples;
    s->imu_has_gyro = true;
    s->imu_file = relpath("imu0/data.csv");
    s->cam_from_imu = c0.body_from_sensor.inverse() * body_from_imu;
    Hasher h;
    h.Field(imu.content_digest.Hex());
    for (int i = 0; i < 16; ++i) h.Field(fmt::format("{:.17g}", s->cam_from_imu.matrix()(i / 4, i % 4)));
    s->imu_digest = h.Finish();
  }

  // Ground truth: EuRoC's own (the body frame), else a TUM file beside mav0/.
  const fs::path beside = rel == "." ? dir.parent_path() : dir;
  std::vector<StampedPose> gt;
  if (fs::is_regular_file(mav0 / "state_groundtruth_estimate0/data.csv")) {
    gt = ReadEurocGroundTruth(mav0 / "state_groundtruth_estimate0/data.csv");
    s->groundtruth_file = relpath("state_groundtruth_estimate0/data.csv");
  } else if (const auto tum = FindTumBeside(beside)) {
    gt = ParseTumTrajectory(ReadInputFile(*tum), tum->string());
    s->groundtruth_file = fs::relative(*tum, dir).lexically_normal().string();
    // A TUM file converted from EuRoC's CSV may keep its nanosecond stamps: no recording is 30 years
    // long, so stamps past 1e15 are nanoseconds when the images' are seconds.
    if (!gt.empty() && gt.front().t > 1e15 && !frames->empty() && frames->front().t < 1e12) {
      for (StampedPose& p : gt) p.t *= 1e-9;
      s->groundtruth_file += " (timestamps in ns)";
    }
  }
  if (!gt.empty() && opts.groundtruth_frame != "camera") {
    // Poses of the body: the left camera is at world_from_body * T_BS(cam0).
    for (StampedPose& p : gt) p.world_from_cam = p.world_from_cam * c0.body_from_sensor;
    s->groundtruth_file += " (body poses, moved into cam0 by its T_BS)";
  }
  s->groundtruth = std::move(gt);
}

void ReadPlain(const fs::path& dir, const DecodeOptions& opts, SessionInfo* s, std::vector<FrameRecord>* frames) {
  const fs::path calib = dir / "calib.yaml";
  if (!fs::is_regular_file(calib))
    throw InputError(calib.string() + ": file missing (a left/ right/ stereo session needs the cameras' calibration: "
                                      "left:, right:, right_from_left: or baseline:)");
  const StereoCalib c = ParseStereoCalib(ReadInputFile(calib), calib.string());
  s->stereo = MakeStereoRig(c.left, c.right, c.right_from_left, calib.string());
  s->stereo_calibration = "calib.yaml";
  const auto left = SortedImages(dir / "left");
  const auto right = SortedImages(dir / "right");
  s->rgb_listed = left.size();
  s->depth_listed = right.size();
  if (left.empty()) throw InputError((dir / "left").string() + ": no images (PNG or JPEG)");
  const fs::path times = dir / "times.txt";
  if (!fs::is_regular_file(times)) {
    // No timestamps: pairs by sorted file name at decode.fps.
    if (left.size() != right.size())
      throw InputError(fmt::format("{}: {} left images but {} right images; without times.txt the pairs are made by "
                                   "sorted file name",
                                   dir.string(), left.size(), right.size()));
    for (size_t i = 0; i < left.size(); ++i)
      frames->push_back({static_cast<double>(i) / opts.fps, "left/" + left[i], static_cast<double>(i) / opts.fps, "",
                         "left/" + left[i], "", "right/" + right[i], "right/" + right[i]});
    return;
  }
  const std::string name = times.string();
  size_t columns = 0;
  ForEachDataLine(ReadInputFile(times), [&](int line, const std::vector<std::string_view>& f) {
    if (columns == 0) columns = f.size();
    if (f.size() != columns || (columns != 1 && columns != 2))
      throw InputError(fmt::format("{}:{}: expected 'timestamp' or 'timestamp filename' on every line, found {} field(s)",
                                   name, line, f.size()));
    const double t = ParseDoubleField(f[0], name, line);
    if (!frames->empty() && t <= frames->back().t)
      throw InputError(fmt::format("{}:{}: timestamp {:.6f} is not after the line before's; times.txt must be sorted",
                                   name, line, t));
    const size_t k = frames->size();
    std::string file;
    if (columns == 2) {
      file = std::string(f[1]);
    } else {
      if (k >= left.size())
        throw InputError(fmt::format("{}:{}: more timestamps than the {} images in left/", name, line, left.size()));
      file = left[k];
    }
    const std::string at = fmt::format("times.txt:{}", line);
    frames->push_back({t, "left/" + file, t, "", at, "", "right/" + file, at});
  });
  if (frames->empty()) throw InputError(name + ": lists no frames");
  if (columns == 1 && frames->size() != left.size())
    throw InputError(fmt::format("{}: {} timestamps but {} images in left/", name, frames->size(), left.size()));
  if (columns == 1 && right.size() != left.size())
    throw InputError(fmt::format("{}: {} left images but {} right images", dir.string(), left.size(), right.size()));
}

}  // namespace

bool IsEurocFolder(const fs::path& dir) {
  return fs::is_directory(dir / "mav0") || (fs::is_directory(dir / "cam0") && fs::is_directory(dir / "cam1") &&
                                            fs::is_regular_file(dir / "cam0/data.csv"));
}

bool IsPlainStereoFolder(const fs::path& dir) { return fs::is_directory(dir / "left") && fs::is_directory(dir / "right"); }

void ReadStereoSession(const fs::path& dir, const DecodeOptions& opts, SessionInfo* s, std::vector<FrameRecord>* frames) {
  if (opts.colour_scale != 1)
    throw ConfigError("decode.colour_scale: not supported for stereo sessions (the rig's calibration is for the "
                      "recorded size); leave it at 1");
  if (s->format == "euroc") ReadEuroc(dir, opts, s, frames);
  else ReadPlain(dir, opts, s, frames);
  const StereoRig& rig = *s->stereo;
  s->intrinsics = rig.rectified;
  s->intrinsics_source = fmt::format("{}, rectified (baseline {:.4f} m)", s->stereo_calibration, rig.baseline);
  s->depth_scale = 0;  // depth from disparity is not in sensor units
}

DepthNoise SessionDepthNoise(const SessionInfo& s, const DecodeOptions& options) {
  if (!s.stereo) return {};
  return {s.stereo->rectified.fx * s.stereo->baseline, options.stereo.disparity_sigma};
}

void MoveIntoRectifiedCamera(SessionInfo* s) {
  if (!s->stereo) return;
  Eigen::Isometry3d rect_from_left = Eigen::Isometry3d::Identity();
  rect_from_left.linear() = s->stereo->rect_from_left;
  if (!s->imu.empty()) {
    s->cam_from_imu = rect_from_left * s->cam_from_imu;
    Hasher h;
    h.Field(s->imu_digest.Hex()).Field("rectified");
    for (int i = 0; i < 9; ++i) h.Field(fmt::format("{:.17g}", s->stereo->rect_from_left(i / 3, i % 3)));
    s->imu_digest = h.Finish();
  }
  const Eigen::Isometry3d left_from_rect = rect_from_left.inverse();
  for (StampedPose& p : s->groundtruth) p.world_from_cam = p.world_from_cam * left_from_rect;
}

}  // namespace recon
