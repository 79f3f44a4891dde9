// Stereo sessions end to end through `recon run`: the plain layout (left/ right/ times.txt
// calib.yaml) as the synthetic generator writes it, with semi-global and with sparse matching; the
// same session rewritten as an EuRoC / ASL recording (greyscale, sensor.yaml with T_BS, an IMU, the
// ground truth of the body frame); and the bad input of both.
#include <gtest/gtest.h>
#include <fmt/format.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include <Eigen/Geometry>

#include <cmath>
#include <fstream>
#include <regex>

#include "pipeline/core/camera.h"
#include "pipeline/core/text.h"
#include "pipeline/core/trajectory_io.h"
#include "pipeline/synth/render.h"
#include "pipeline/synth/scene.h"
#include "pipeline/synth/trajectory.h"
#include "tests/e2e/e2e_support.h"

namespace recon::test {
namespace {

namespace fs = std::filesystem;

void SynthStereo(const fs::path& out) {
  const CommandResult g = Recon({"synth", out.string(), "--frames", "90", "--set", "synth.stereo_baseline=0.12", "--set",
                                 "synth.image_noise=2"});
  ASSERT_EQ(g.exit_code, 0) << g.err;
}

double Ate(const fs::path& work, const std::string& run) { return RunJson(work, run)["metrics"]["ate_m"]["rmse"]; }

void Replace(const fs::path& file, const std::string& pattern, const std::string& with) {
  const std::string text = ReadFileOrDie(file);
  std::ofstream(file) << std::regex_replace(text, std::regex(pattern), with);
}

std::string Matrix4Yaml(const Eigen::Isometry3d& T) {
  const Eigen::Matrix4d m = T.matrix();
  std::string s = "T_BS:\n  cols: 4\n  rows: 4\n  data: [";
  for (int i = 0; i < 16; ++i) s += fmt::format("{}{:.17g}", i ? ", " : "", m(i / 4, i % 4));
  return s + "]\n";
}

// cam0's pose in the body frame, turned about z as on EuRoC's rig and a few cm from the IMU.
Eigen::Isometry3d BodyFromCam0() {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = (Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(0.03, Eigen::Vector3d::UnitX()))
                   .toRotationMatrix();
  T.translation() = Eigen::Vector3d(-0.02, -0.065, 0.01);
  return T;
}

// The plain stereo session rewritten as EuRoC's mav0/: greyscale PNGs named by their nanosecond
// stamps, data.csv and sensor.yaml per camera, imu0/ in the body frame (the generator's IMU is the
// camera's frame: its samples are rotated into the body), and the ground truth as body poses.
void WriteEuroc(const fs::path& plain, const fs::path& out) {
  const fs::path mav0 = out / "mav0";
  const Eigen::Isometry3d body_from_cam0 = BodyFromCam0();
  Eigen::Isometry3d cam0_from_cam1 = Eigen::Isometry3d::Identity();
  cam0_from_cam1.translation() = Eigen::Vector3d(0.12, 0, 0);
  const Eigen::Isometry3d body_from_cam1 = body_from_cam0 * cam0_from_cam1;
  std::vector<std::pair<long long, std::string>> frames;
  ForEachDataLine(ReadFileOrDie(plain / "times.txt"), [&](int, const std::vector<std::string_view>& f) {
    frames.emplace_back(std::llround(std::stod(std::string(f[0])) * 1e9), std::string(f[1]));
  });
  for (const auto& [cam, folder, T] : {std::tuple<const char*, const char*, Eigen::Isometry3d>{"cam0", "left", body_from_cam0},
                                       {"cam1", "right", body_from_cam1}}) {
    fs::create_directories(mav0 / cam / "data");
    std::ofstream csv(mav0 / cam / "data.csv");
    csv << "#timestamp [ns],filename\n";
    for (const auto& [ns, name] : frames) {
      cv::Mat grey;
      cv::cvtColor(cv::imread((plain / folder / name).string()), grey, cv::COLOR_BGR2GRAY);
      ASSERT_TRUE(cv::imwrite((mav0 / cam / "data" / fmt::format("{}.png", ns)).string(), grey));
      csv << fmt::format("{},{}.png\n", ns, ns);
    }
    std::ofstream(mav0 / cam / "sensor.yaml")
        << "%YAML:1.0\nsensor_type: camera\ncomment: written by the stereo test\n" << Matrix4Yaml(T)
        << "rate_hz: 30\nresolution: [640, 480]\ncamera_model: pinhole\nintrinsics: [525, 525, 319.5, 239.5]\n"
           "distortion_model: radial-tangential\ndistortion_coefficients: [0, 0, 0, 0]\n";
  }
  // IMU: body = IMU frame (T_BS identity); samples rotated from the camera's frame into the body's.
  fs::create_directories(mav0 / "imu0");
  std::ofstream(mav0 / "imu0/sensor.yaml") << "sensor_type: imu\n" << Matrix4Yaml(Eigen::Isometry3d::Identity());
  std::ofstream imu(mav0 / "imu0/data.csv");
  imu << "#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y,w_RS_S_z,a_RS_S_x [m s^-2],a_RS_S_y,a_RS_S_z\n";
  const Eigen::Matrix3d R = body_from_cam0.linear();
  ForEachDataLine(ReadFileOrDie(plain / "imu.csv"), [&](int, const std::vector<std::string_view>& f) {
    double v[7];
    for (int k = 0; k < 7; ++k) v[k] = std::stod(std::string(f[static_cast<size_t>(k)]));
    const Eigen::Vector3d w = R * Eigen::Vector3d(v[1], v[2], v[3]), a = R * Eigen::Vector3d(v[4], v[5], v[6]);
    imu << fmt::format("{},{:.9g},{:.9g},{:.9g},{:.9g},{:.9g},{:.9g}\n", std::llround(v[0] * 1e9), w.x(), w.y(), w.z(),
                       a.x(), a.y(), a.z());
  });
  // Ground truth of the body: world_from_body = world_from_cam0 * cam0_from_body.
  fs::create_directories(mav0 / "state_groundtruth_estimate0");
  std::ofstream gt(mav0 / "state_groundtruth_estimate0/data.csv");
  gt << "#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], q_RS_z []\n";
  for (const StampedPose& p :
       ParseTumTrajectory(ReadFileOrDie(plain / "groundtruth.txt"), (plain / "groundtruth.txt").string())) {
    const Eigen::Isometry3d body = p.world_from_cam * body_from_cam0.inverse();
    const Eigen::Quaterniond q(body.linear());
    gt << fmt::format("{},{:.9f},{:.9f},{:.9f},{:.12f},{:.12f},{:.12f},{:.12f}\n", std::llround(p.t * 1e9),
                      body.translation().x(), body.translation().y(), body.translation().z(), q.w(), q.x(), q.y(), q.z());
  }
}

Eigen::Isometry3d FromRowMajor(const double (&m)[16]) {
  Eigen::Matrix4d T;
  for (int i = 0; i < 16; ++i) T(i / 4, i % 4) = m[i];
  Eigen::Isometry3d out = Eigen::Isometry3d::Identity();
  out.linear() = Eigen::Quaterniond(Eigen::Matrix3d(T.topLeftCorner<3, 3>())).normalized().toRotationMatrix();
  out.translation() = T.topRightCorner<3, 1>();
  return out;
}

// The view of the synthetic room through a camera with lens distortion: rendered by an ideal
// pinhole camera with a margin, then every recorded pixel takes the ideal pixel its undistorted ray
// hits.
cv::Mat RenderDistorted(const synth::Scene& scene, const Intrinsics& k, const Eigen::Isometry3d& world_from_cam) {
  const int margin = 120;
  const Intrinsics ideal = Intrinsics::Of(k.width + 2 * margin, k.height + 2 * margin, k.fx, k.fy, k.cx + margin, k.cy + margin);
  cv::Mat bgr, depth;
  synth::RenderFrame(scene, ideal, world_from_cam, &bgr, &depth);
  std::vector<cv::Point2f> pixels, rays;
  for (int y = 0; y < k.height; ++y)
    for (int x = 0; x < k.width; ++x) pixels.emplace_back(static_cast<float>(x), static_cast<float>(y));
  const cv::Matx33d K(k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1);
  const cv::Mat d = (cv::Mat_<double>(1, 5) << k.dist[0], k.dist[1], k.dist[2], k.dist[3], k.dist[4]);
  cv::undistortPoints(pixels, rays, K, d);
  cv::Mat map_x(k.height, k.width, CV_32FC1), map_y(k.height, k.width, CV_32FC1);
  for (int i = 0; i < k.width * k.height; ++i) {
    map_x.at<float>(i / k.width, i % k.width) = static_cast<float>(ideal.fx * rays[static_cast<size_t>(i)].x + ideal.cx);
    map_y.at<float>(i / k.width, i % k.width) = static_cast<float>(ideal.fy * rays[static_cast<size_t>(i)].y + ideal.cy);
  }
  cv::Mat out, grey;
  cv::remap(bgr, out, map_x, map_y, cv::INTER_LINEAR, cv::BORDER_CONSTANT);
  cv::cvtColor(out, grey, cv::COLOR_BGR2GRAY);
  return grey;
}

// A recording as EuRoC's come and as the issue describes the one we will be run on: greyscale
// 752x480 images with radial-tangential distortion, sensor.yaml with T_BS for both cameras (EuRoC's
// published calibration: the cameras 11 cm apart and not parallel), no imu0/, and the ground truth
// of the body frame as a TUM file beside mav0/. Rendered from the synthetic room at 20 Hz.
TEST(StereoTest, AnUnrectifiedDistortedEurocRecordingRunsWithTheDefaults) {
  TempDir dir("recon-stereo");
  const fs::path rec = dir / "V1_synth", mav0 = rec / "mav0";
  const Intrinsics cam0 = Intrinsics::Of(752, 480, 458.654, 457.296, 367.215, 248.375,
                                         {-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05, 0});
  const Intrinsics cam1 = Intrinsics::Of(752, 480, 457.587, 456.134, 379.999, 255.238,
                                         {-0.28368365, 0.07451284, -0.00010473, -3.55590700e-05, 0});
  const double tbs0[16] = {0.0148655429818, -0.999880929698, 0.00414029679422, -0.0216401454975,
                           0.999557249008,  0.0149672133247, 0.025715529948,   -0.064676986768,
                           -0.0257744366974, 0.00375618835797, 0.999660727178, 0.00981073058949,
                           0, 0, 0, 1};
  const double tbs1[16] = {0.0125552670891, -0.999755099723, 0.0182237714554, -0.0198435579556,
                           0.999598781151,  0.0130119051815, 0.0251588363115, 0.0453689425024,
                           -0.0253898008918, 0.0179005838253, 0.999517347078, 0.00786212447038,
                           0, 0, 0, 1};
  const Eigen::Isometry3d body_from_cam0 = FromRowMajor(tbs0), body_from_cam1 = FromRowMajor(tbs1);
  synth::SynthOptions o;
  o.frames = 200;  // a 10 s loop at 20 Hz, of which the first 90 frames are written
  o.fps = 20;
  o.Check();
  const synth::Scene scene = synth::Scene::Make(o.seed);
  const synth::Trajectory trajectory(o);
  const int n = 90;
  fs::create_directories(mav0);
  std::ofstream tum(rec / "ground_truth.tum");
  for (const auto& [cam, k, body_from] : {std::tuple<const char*, Intrinsics, Eigen::Isometry3d>{"cam0", cam0, body_from_cam0},
                                          {"cam1", cam1, body_from_cam1}}) {
    fs::create_directories(mav0 / cam / "data");
    std::ofstream csv(mav0 / cam / "data.csv");
    csv << "#timestamp [ns],filename\n";
    for (int i = 0; i < n; ++i) {
      const double t = i / o.fps;
      const long long ns = 1403715273262142976LL + static_cast<long long>(std::llround(t * 1e9));
      const Eigen::Isometry3d world_from_cam0 = trajectory.WorldFromCam(t);
      const Eigen::Isometry3d world_from_cam = world_from_cam0 * body_from_cam0.inverse() * body_from;
      ASSERT_TRUE(cv::imwrite((mav0 / cam / "data" / fmt::format("{}.png", ns)).string(),
                              RenderDistorted(scene, k, world_from_cam)));
      csv << fmt::format("{},{}.png\n", ns, ns);
      if (std::string(cam) == "cam0") {
        const Eigen::Isometry3d body = world_from_cam0 * body_from_cam0.inverse();
        const Eigen::Quaterniond q(body.linear());
        tum << fmt::format("{:.9f} {:.9f} {:.9f} {:.9f} {:.12f} {:.12f} {:.12f} {:.12f}\n", ns * 1e-9,
                           body.translation().x(), body.translation().y(), body.translation().z(), q.x(), q.y(), q.z(),
                           q.w());
      }
    }
    std::ofstream(mav0 / cam / "sensor.yaml")
        << "%YAML:1.0\nsensor_type: camera\n" << Matrix4Yaml(body_from)
        << fmt::format("rate_hz: 20\nresolution: [752, 480]\ncamera_model: pinhole\nintrinsics: [{}, {}, {}, {}]\n"
                       "distortion_model: radial-tangential\ndistortion_coefficients: [{}, {}, {}, {}]\n",
                       k.fx, k.fy, k.cx, k.cy, k.dist[0], k.dist[1], k.dist[2], k.dist[3]);
  }
  tum.close();
  const fs::path work = dir / "work";
  const CommandResult r = Recon({"run", rec.string(), "--work", work.string(), "-q"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto run = RunJson(work, "V1_synth");
  EXPECT_EQ(run["session"]["format"], "euroc");
  EXPECT_EQ(run["session"]["stereo"]["rectified_by_decode"], true);
  EXPECT_GT(run["session"]["stereo"]["rectification_rotation_deg"].get<double>(), 0.1);
  EXPECT_EQ(run["session"]["imu"], nullptr);
  EXPECT_EQ(run["session"]["groundtruth"], "ground_truth.tum (body poses, moved into cam0 by its T_BS)");
  EXPECT_EQ(run["metrics"]["associated"], n);
  std::cerr << "distorted EuRoC layout: ATE " << Ate(work, "V1_synth") << " m\n";
  EXPECT_LT(Ate(work, "V1_synth"), 0.01);
  // Taken as cam0's poses (all stages cached: only the evaluation differs), the ground truth is off
  // by cam0's 7 cm lever arm.
  const CommandResult c = Recon({"run", rec.string(), "--work", work.string(), "--name", "as_camera", "-q", "--set",
                                 "decode.groundtruth_frame=camera"});
  ASSERT_EQ(c.exit_code, 0) << c.err;
  std::cerr << "  ground truth taken as cam0's poses: ATE " << Ate(work, "as_camera") << " m\n";
  EXPECT_GT(Ate(work, "as_camera"), 2 * Ate(work, "V1_synth"));
  // The TUM file with EuRoC's nanosecond stamps kept: read as nanoseconds, the same evaluation.
  std::string ns_text;
  ForEachDataLine(ReadFileOrDie(rec / "ground_truth.tum"), [&](int, const std::vector<std::string_view>& f) {
    ns_text += fmt::format("{}", std::llround(std::stod(std::string(f[0])) * 1e9));
    for (size_t k = 1; k < f.size(); ++k) ns_text += " " + std::string(f[k]);
    ns_text += "\n";
  });
  std::ofstream(rec / "ground_truth.tum") << ns_text;
  const CommandResult ns = Recon({"run", rec.string(), "--work", work.string(), "--name", "ns", "-q"});
  ASSERT_EQ(ns.exit_code, 0) << ns.err;
  EXPECT_EQ(RunJson(work, "ns")["metrics"]["associated"], n);
  EXPECT_NEAR(Ate(work, "ns"), Ate(work, "V1_synth"), 1e-4);
}

TEST(StereoTest, APlainStereoSessionRunsWithSemiGlobalAndWithSparseMatching) {
  TempDir dir("recon-stereo");
  const fs::path session = dir / "rig";
  ASSERT_NO_FATAL_FAILURE(SynthStereo(session));
  const fs::path work = dir / "work";
  for (const char* method : {"sgbm", "sparse"}) {
    const CommandResult r = Recon({"run", session.string(), "--work", work.string(), "--name", method, "-q", "--set",
                                   std::string("stereo.method=") + method});
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const auto run = RunJson(work, method);
    EXPECT_EQ(run["session"]["format"], "stereo");
    EXPECT_EQ(run["session"]["stereo"]["baseline_m"], 0.12);
    EXPECT_EQ(run["session"]["stereo"]["method"], method);
    EXPECT_EQ(run["frames_used"], 90);
    std::cerr << method << ": ATE " << Ate(work, method) << " m\n";
    EXPECT_LT(Ate(work, method), 0.01) << method;
  }
  // The rectification and depth check image: the pair as an anaglyph beside the depth.
  const fs::path overlay = dir / "overlay.png";
  const CommandResult o = Recon({"overlay", session.string(), "--frame", "10", "--out", overlay.string()});
  ASSERT_EQ(o.exit_code, 0) << o.err;
  const cv::Mat image = cv::imread(overlay.string());
  EXPECT_EQ(image.cols, 2 * 640);
  EXPECT_EQ(image.rows, 480);
}

TEST(StereoTest, AnEurocRecordingRunsWithItsCalibrationImuAndBodyGroundTruth) {
  TempDir dir("recon-stereo");
  const fs::path plain = dir / "rig", euroc = dir / "MH_synth";
  ASSERT_NO_FATAL_FAILURE(SynthStereo(plain));
  ASSERT_NO_FATAL_FAILURE(WriteEuroc(plain, euroc));
  const fs::path work = dir / "work";
  const CommandResult r = Recon({"run", euroc.string(), "--work", work.string(), "-q"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto run = RunJson(work, "MH_synth");
  EXPECT_EQ(run["session"]["format"], "euroc");
  EXPECT_NEAR(run["session"]["stereo"]["baseline_m"].get<double>(), 0.12, 1e-9);
  EXPECT_EQ(run["session"]["imu"]["samples"].get<int>() > 0, true);
  EXPECT_EQ(run["metrics"]["associated"], 90);
  // The ground truth is of the body: had it been taken as cam0's poses, the 7 cm lever arm would show.
  std::cerr << "EuRoC layout: ATE " << Ate(work, "MH_synth") << " m\n";
  EXPECT_LT(Ate(work, "MH_synth"), 0.01);

  // The same recording given as mav0/ itself.
  const CommandResult m = Recon({"run", (euroc / "mav0").string(), "--work", work.string(), "--name", "mav0", "-q"});
  ASSERT_EQ(m.exit_code, 0) << m.err;
  EXPECT_EQ(RunJson(work, "mav0")["frames_used"], 90);

  // A right image missing: exit 3 naming it and its data.csv line.
  const std::string csv = ReadFileOrDie(euroc / "mav0/cam1/data.csv");
  const size_t line2 = csv.find('\n') + 1;
  const std::string missing = csv.substr(line2, csv.find(',', line2) - line2);  // the first frame's stamp
  fs::remove(euroc / "mav0/cam1/data" / (missing + ".png"));
  const CommandResult bad = Recon({"run", euroc.string(), "--work", work.string(), "-q"});
  EXPECT_EQ(bad.exit_code, 3) << bad.err;
  EXPECT_NE(bad.err.find(missing + ".png (cam1/data.csv:2): file does not exist"), std::string::npos) << bad.err;
}

TEST(StereoTest, BadStereoInputIsExit3NamingTheFileAndKey) {
  TempDir dir("recon-stereo");
  const fs::path session = dir / "rig";
  ASSERT_NO_FATAL_FAILURE(SynthStereo(session));
  const fs::path work = dir / "work";
  auto run = [&] { return Recon({"run", session.string(), "--work", work.string(), "-q", "--until", "decode"}); };

  // A right image of another size.
  const std::string first = "1000.000000.png";
  const cv::Mat right = cv::imread((session / "right" / first).string());
  cv::Mat half;
  cv::resize(right, half, cv::Size(320, 240));
  ASSERT_TRUE(cv::imwrite((session / "right" / first).string(), half));
  CommandResult r = run();
  EXPECT_EQ(r.exit_code, 3) << r.err;
  EXPECT_NE(r.err.find("right/" + first + " (times.txt:3): image is 320x240 but the camera (calib.yaml) is 640x480"),
            std::string::npos)
      << r.err;
  // Missing.
  fs::remove(session / "right" / first);
  r = run();
  EXPECT_EQ(r.exit_code, 3) << r.err;
  EXPECT_NE(r.err.find("right/" + first + " (times.txt:3): file does not exist"), std::string::npos) << r.err;
  ASSERT_TRUE(cv::imwrite((session / "right" / first).string(), right));
  EXPECT_EQ(run().exit_code, 0);

  // A baseline that is not positive.
  Replace(session / "calib.yaml", "baseline: 0.12", "baseline: 0");
  r = run();
  EXPECT_EQ(r.exit_code, 3) << r.err;
  EXPECT_NE(r.err.find("calib.yaml:3: baseline: must be positive"), std::string::npos) << r.err;
  // No calibration at all.
  fs::remove(session / "calib.yaml");
  r = run();
  EXPECT_EQ(r.exit_code, 3) << r.err;
  EXPECT_NE(r.err.find("calib.yaml: file missing"), std::string::npos) << r.err;
  // decode.mode says what the folder must be.
  const CommandResult mode = Recon({"run", session.string(), "--work", work.string(), "-q", "--set", "decode.mode=rgbd"});
  EXPECT_EQ(mode.exit_code, 3) << mode.err;
  EXPECT_NE(mode.err.find("decode.mode is rgbd but the folder is a stereo session"), std::string::npos) << mode.err;
}

}  // namespace
}  // namespace recon::test
