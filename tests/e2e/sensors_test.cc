// Sensors as they come: a session whose depth camera is not the colour camera (session.yaml
// depth_camera: + depth_to_colour:, registered by decode), the 7-Scenes / 3DMatch layout, and the bad
// input of both, end to end through `recon run`. Sessions come from the synthetic generator.
#include <gtest/gtest.h>
#include <fmt/format.h>
#include <opencv2/imgcodecs.hpp>

#include <fstream>
#include <regex>

#include "pipeline/core/trajectory_io.h"
#include "tests/e2e/e2e_support.h"

namespace recon::test {
namespace {

namespace fs = std::filesystem;

const std::vector<std::string> kDepthCamera = {
    "--set", "synth.depth_width=512",    "--set", "synth.depth_height=424",  "--set", "synth.depth_fx=365",
    "--set", "synth.depth_fy=365",       "--set", "synth.depth_cx=255.5",    "--set", "synth.depth_cy=211.5",
    "--set", "synth.depth_baseline=0.05", "--set", "synth.depth_yaw_deg=2"};

void Synth(const fs::path& out, const std::vector<std::string>& more = {}) {
  std::vector<std::string> args = {"synth", out.string(), "--frames", "90"};
  args.insert(args.end(), more.begin(), more.end());
  const CommandResult g = Recon(args);
  ASSERT_EQ(g.exit_code, 0) << g.err;
}

double Ate(const fs::path& work, const std::string& run) { return RunJson(work, run)["metrics"]["ate_m"]["rmse"]; }

void Replace(const fs::path& file, const std::string& pattern, const std::string& with) {
  const std::string text = ReadFileOrDie(file);
  std::ofstream(file) << std::regex_replace(text, std::regex(pattern), with);
}

TEST(SensorsTest, AnUnregisteredSessionIsRegisteredByDecodeAndItsSizesAreChecked) {
  TempDir dir("recon-sensors");
  const fs::path session = dir / "kinect2";
  ASSERT_NO_FATAL_FAILURE(Synth(session, kDepthCamera));
  const fs::path work = dir / "work";
  const CommandResult r = Recon({"run", session.string(), "--work", work.string(), "-q"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_LT(Ate(work, "kinect2"), 0.01);
  // The calibration check: the frame before (stretched) and after registration, side by side.
  const fs::path overlay = dir / "overlay.png";
  const CommandResult o = Recon({"overlay", session.string(), "--frame", "10", "--out", overlay.string()});
  ASSERT_EQ(o.exit_code, 0) << o.err;
  const cv::Mat image = cv::imread(overlay.string());
  EXPECT_EQ(image.cols, 2 * 640);
  EXPECT_EQ(image.rows, 480);
  EXPECT_EQ(Recon({"overlay", session.string(), "--frame", "90", "--out", overlay.string()}).exit_code, 2);
  // The depth images are 512x424: a depth_camera that says otherwise is bad input naming the key.
  Replace(session / "session.yaml", "width: 512", "width: 640");
  const CommandResult bad = Recon({"run", session.string(), "--work", work.string(), "-q"});
  EXPECT_EQ(bad.exit_code, 3) << bad.err;
  EXPECT_NE(bad.err.find("depth is 512x424 but depth_camera"), std::string::npos) << bad.err;
  // Without depth_to_colour: one error line naming the key.
  Replace(session / "session.yaml", "depth_to_colour:[^\n]*\n  rotation:[^\n]*\n  translation:[^\n]*\n", "");
  const CommandResult no_pose = Recon({"run", session.string(), "--work", work.string(), "-q"});
  EXPECT_EQ(no_pose.exit_code, 3) << no_pose.err;
  EXPECT_NE(no_pose.err.find("session.yaml:1: depth_to_colour: missing"), std::string::npos) << no_pose.err;
  EXPECT_EQ(Lines(no_pose.err).size(), 1u) << no_pose.err;
}

// The synthetic session rewritten in the 7-Scenes / 3DMatch layout: frame-NNNNNN.color.png,
// frame-NNNNNN.depth.png in mm, frame-NNNNNN.pose.txt (4x4 camera-to-world), camera-intrinsics.txt.
TEST(SensorsTest, TheSevenScenesLayoutIsDetectedAndItsPosesAreTheGroundTruth) {
  TempDir dir("recon-sensors");
  const fs::path tum = dir / "tum", seven = dir / "office-seq-01";
  ASSERT_NO_FATAL_FAILURE(Synth(tum));
  fs::create_directories(seven);
  const std::vector<StampedPose> gt =
      ParseTumTrajectory(ReadFileOrDie(tum / "groundtruth.txt"), (tum / "groundtruth.txt").string());
  std::vector<fs::path> colours;
  for (const auto& e : fs::directory_iterator(tum / "rgb")) colours.push_back(e.path());
  std::sort(colours.begin(), colours.end());
  ASSERT_EQ(colours.size(), gt.size());
  for (size_t i = 0; i < colours.size(); ++i) {
    const std::string stem = fmt::format("frame-{:06d}", i);
    fs::copy_file(colours[i], seven / (stem + ".color.png"));
    const cv::Mat depth = cv::imread((tum / "depth" / colours[i].filename()).string(), cv::IMREAD_UNCHANGED);
    cv::Mat mm;
    depth.convertTo(mm, CV_16U, 1000.0 / 5000.0);
    mm.setTo(65535, depth == 0);  // 7-Scenes marks missing depth 65535
    ASSERT_TRUE(cv::imwrite((seven / (stem + ".depth.png")).string(), mm));
    const Eigen::Matrix4d T = gt[i].world_from_cam.matrix();
    std::ofstream pose(seven / (stem + ".pose.txt"));
    for (int r = 0; r < 4; ++r) pose << fmt::format("{:.9e} {:.9e} {:.9e} {:.9e}\n", T(r, 0), T(r, 1), T(r, 2), T(r, 3));
  }
  std::ofstream(seven / "camera-intrinsics.txt") << "525 0 319.5\n0 525 239.5\n0 0 1\n";

  const fs::path work = dir / "work";
  const CommandResult r = Recon({"run", seven.string(), "--work", work.string(), "-q"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto run = RunJson(work, "office-seq-01");
  EXPECT_EQ(run["session"]["format"], "7scenes");
  EXPECT_EQ(run["session"]["intrinsics_source"], "camera-intrinsics.txt");
  EXPECT_EQ(run["session"]["depth_scale"], 1000.0);
  EXPECT_EQ(run["frames_used"], 90);
  EXPECT_EQ(run["metrics"]["associated"], 90);  // every frame's pose.txt is its ground truth
  EXPECT_LT(Ate(work, "office-seq-01"), 0.01);

  // A colour frame without its depth names the missing file.
  fs::remove(seven / "frame-000042.depth.png");
  const CommandResult bad = Recon({"run", seven.string(), "--work", work.string(), "-q"});
  EXPECT_EQ(bad.exit_code, 3) << bad.err;
  EXPECT_NE(bad.err.find("frame-000042.depth.png: file missing"), std::string::npos) << bad.err;
}

}  // namespace
}  // namespace recon::test
