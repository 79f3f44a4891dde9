// Stereo sessions: the rig's rectification against projection with the recorded cameras, depth from
// semi-global and sparse matching against ray-cast depth of the synthetic room, the stereo noise
// model, and the rig's bad-input errors.
#include <gtest/gtest.h>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <vector>

#include "pipeline/core/error.h"
#include "pipeline/synth/render.h"
#include "pipeline/synth/scene.h"
#include "pipeline/synth/trajectory.h"
#include "stages/decode/session_yaml.h"
#include "stages/decode/stereo.h"

namespace recon {
namespace {

Eigen::Isometry3d RightFromLeft(double baseline, const Eigen::Matrix3d& R = Eigen::Matrix3d::Identity()) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = R;
  T.translation() = -R * Eigen::Vector3d(baseline, 0, 0);  // the right camera's centre at (b, 0, 0) in the left frame
  return T;
}

template <typename Fn>
void ExpectInputError(Fn fn, const std::string& part) {
  try {
    fn();
    ADD_FAILURE() << "no InputError (expected one mentioning '" << part << "')";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(part), std::string::npos) << e.what();
  }
}

// The pixel of p (in that camera's frame) in a recorded camera with its distortion.
cv::Point2d ProjectDistorted(const Intrinsics& k, const Eigen::Vector3d& p) {
  std::vector<cv::Point3d> in{{p.x(), p.y(), p.z()}};
  std::vector<cv::Point2d> out;
  const cv::Matx33d K(k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1);
  const cv::Mat d = (cv::Mat_<double>(1, 5) << k.dist[0], k.dist[1], k.dist[2], k.dist[3], k.dist[4]);
  cv::projectPoints(in, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), K, d, out);
  return out[0];
}

// An unrectified rig (distortion, the right camera turned 1.5 degrees and 3 mm off the axis): a point
// lands on the same row of both rectified images, and the rectification maps send its rectified
// pixels back to where the recorded cameras see it.
TEST(StereoRigTest, RectificationPutsAPointOnOneRowAndTheMapsFindItInTheRecordedImages) {
  const Intrinsics left = Intrinsics::Of(752, 480, 458.7, 457.3, 367.2, 248.4, {-0.28, 0.074, 2e-4, 1.8e-5, 0});
  const Intrinsics right = Intrinsics::Of(752, 480, 457.6, 456.1, 379.9, 255.2, {-0.284, 0.074, -1e-4, -3.5e-5, 0});
  const Eigen::Matrix3d R = Eigen::AngleAxisd(1.5 * M_PI / 180, Eigen::Vector3d(0.2, 1, 0.1).normalized()).toRotationMatrix();
  Eigen::Isometry3d right_from_left = RightFromLeft(0.11, R);
  right_from_left.translation() += Eigen::Vector3d(0, 0.003, -0.002);
  const StereoRig rig = MakeStereoRig(left, right, right_from_left, "test");
  ASSERT_TRUE(rig.needs_remap);
  EXPECT_NEAR(rig.baseline, right_from_left.translation().norm(), 1e-9);
  EXPECT_NEAR((rig.rect_from_left * rig.rect_from_left.transpose() - Eigen::Matrix3d::Identity()).norm(), 0, 1e-9);
  EXPECT_FALSE(rig.rectified.HasDistortion());
  int checked = 0;
  for (double x : {-0.8, -0.3, 0.0, 0.4, 0.9})
    for (double y : {-0.5, 0.0, 0.45})
      for (double z : {1.0, 2.5, 6.0}) {
        const Eigen::Vector3d p_left(x * z / 1.5, y * z / 1.5, z);
        const Eigen::Vector3d p_rect = rig.rect_from_left * p_left;
        // The rectified right camera is the rectified left one moved by the baseline along x.
        const Eigen::Vector3d p_rect_right = p_rect - Eigen::Vector3d(rig.baseline, 0, 0);
        const Eigen::Vector2d ul = rig.rectified.Project(p_rect), ur = rig.rectified.Project(p_rect_right);
        if (ul.x() < 20 || ul.x() > 730 || ul.y() < 20 || ul.y() > 460 || ur.x() < 20 || ur.x() > 730) continue;
        EXPECT_NEAR(ul.y(), ur.y(), 1e-6);
        EXPECT_NEAR(ul.x() - ur.x(), rig.rectified.fx * rig.baseline / p_rect.z(), 1e-6);  // d = f b / z
        // The maps at those rectified pixels point at the recorded pixels.
        const cv::Point2d l = ProjectDistorted(left, p_left), r = ProjectDistorted(right, right_from_left * p_left);
        auto sample = [](const cv::Mat& m, const Eigen::Vector2d& u) {
          cv::Mat out;
          cv::remap(m, out, cv::Mat(1, 1, CV_32FC1, cv::Scalar(u.x())), cv::Mat(1, 1, CV_32FC1, cv::Scalar(u.y())),
                    cv::INTER_LINEAR);
          return static_cast<double>(out.at<float>(0, 0));
        };
        EXPECT_NEAR(sample(rig.map_lx, ul), l.x, 0.05);
        EXPECT_NEAR(sample(rig.map_ly, ul), l.y, 0.05);
        EXPECT_NEAR(sample(rig.map_rx, ur), r.x, 0.05);
        EXPECT_NEAR(sample(rig.map_ry, ur), r.y, 0.05);
        ++checked;
      }
  EXPECT_GE(checked, 20);
}

TEST(StereoRigTest, APairRectifiedAlreadyIsUsedAsItIs) {
  const Intrinsics k = Intrinsics::Of(640, 480, 525, 525, 319.5, 239.5);
  const StereoRig rig = MakeStereoRig(k, k, RightFromLeft(0.12), "calib.yaml");
  EXPECT_FALSE(rig.needs_remap);
  EXPECT_DOUBLE_EQ(rig.baseline, 0.12);
  EXPECT_DOUBLE_EQ(rig.rectified.fx, 525);
  // sigma_z = z^2 sigma_d / (f b): at 2 m with 0.25 px, 4 * 0.25 / 63 m.
  EXPECT_NEAR(rig.DepthSigma(2.0, 0.25), 4 * 0.25 / (525 * 0.12), 1e-15);
  // The disparity range covers min_depth: f b / 0.3 = 210 px -> 224.
  StereoOptions o;
  EXPECT_EQ(StereoDisparities(rig, o), 224);
}

TEST(StereoRigTest, BadRigsAreInputErrorsThatSayWhatIsWrong) {
  const Intrinsics k = Intrinsics::Of(640, 480, 525, 525, 319.5, 239.5);
  ExpectInputError([&] { MakeStereoRig(k, k, RightFromLeft(0), "calib.yaml"); }, "must be positive");
  ExpectInputError([&] { MakeStereoRig(k, k, RightFromLeft(-0.12), "calib.yaml"); }, "swapped");
  Eigen::Isometry3d vertical = Eigen::Isometry3d::Identity();
  vertical.translation() = Eigen::Vector3d(0, -0.1, 0);
  ExpectInputError([&] { MakeStereoRig(k, k, vertical, "calib.yaml"); }, "side-by-side");
  Intrinsics small = k;
  small.width = 320;
  ExpectInputError([&] { MakeStereoRig(k, small, RightFromLeft(0.12), "calib.yaml"); }, "one size");
}

// EuRoC's cam0/sensor.yaml as it is published (OpenCV's %YAML:1.0 line included).
const char* const kEurocCam0 = R"(%YAML:1.0
sensor_type: camera
comment: VI-Sensor cam0 (MT9M034)

# Sensor extrinsics wrt. the body-frame.
T_BS:
  cols: 4
  rows: 4
  data: [0.0148655429818, -0.999880929698, 0.00414029679422, -0.0216401454975,
         0.999557249008, 0.0149672133247, 0.025715529948, -0.064676986768,
        -0.0257744366974, 0.00375618835797, 0.999660727178, 0.00981073058949,
         0.0, 0.0, 0.0, 1.0]

# Camera specific definitions.
rate_hz: 20
resolution: [752, 480]
camera_model: pinhole
intrinsics: [458.654, 457.296, 367.215, 248.375] #fu, fv, cu, cv
distortion_model: radial-tangential
distortion_coefficients: [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]
)";

TEST(StereoCalibrationTest, EurocSensorYamlIsReadAsPublished) {
  const EurocSensor s = ParseEurocSensor(kEurocCam0, "cam0/sensor.yaml", true);
  EXPECT_EQ(s.camera.width, 752);
  EXPECT_EQ(s.camera.height, 480);
  EXPECT_DOUBLE_EQ(s.camera.fx, 458.654);
  EXPECT_DOUBLE_EQ(s.camera.cy, 248.375);
  EXPECT_DOUBLE_EQ(s.camera.dist[0], -0.28340811);
  EXPECT_DOUBLE_EQ(s.camera.dist[3], 1.76187114e-05);
  EXPECT_DOUBLE_EQ(s.camera.dist[4], 0);
  EXPECT_NEAR(s.body_from_sensor.translation().y(), -0.064676986768, 1e-12);
  EXPECT_NEAR((s.body_from_sensor.linear() * s.body_from_sensor.linear().transpose() - Eigen::Matrix3d::Identity()).norm(),
              0, 1e-12);
  // Equidistant (fisheye) distortion is not silently read as radial-tangential.
  std::string fisheye = kEurocCam0;
  fisheye.replace(fisheye.find("radial-tangential"), 17, "equidistant");
  ExpectInputError([&] { ParseEurocSensor(fisheye, "cam0/sensor.yaml", true); },
                   "cam0/sensor.yaml:19: distortion_model: 'equidistant' is not supported");
  std::string no_tbs = kEurocCam0;
  no_tbs.replace(no_tbs.find("T_BS"), 4, "T_XX");
  ExpectInputError([&] { ParseEurocSensor(no_tbs, "cam0/sensor.yaml", true); }, "T_BS: missing");
}

TEST(StereoCalibrationTest, CalibYamlErrorsNameTheLineAndKey) {
  const std::string left = "left: {width: 640, height: 480, fx: 525, fy: 525, cx: 319.5, cy: 239.5}\n";
  const StereoCalib c = ParseStereoCalib(left + "baseline: 0.12\n", "calib.yaml");
  EXPECT_DOUBLE_EQ(c.right_from_left.translation().x(), -0.12);
  EXPECT_DOUBLE_EQ(c.right.fx, 525);
  ExpectInputError([&] { ParseStereoCalib(left + "baseline: -0.1\n", "calib.yaml"); },
                   "calib.yaml:2: baseline: must be positive");
  ExpectInputError([&] { ParseStereoCalib(left, "calib.yaml"); }, "right_from_left: missing");
  ExpectInputError([&] { ParseStereoCalib(left + "right_from_left: {rotation: [1, 0, 0, 0, 1, 0, 0, 0, 1], "
                                                 "translation: [-0.1, 0, 0]}\n",
                                          "calib.yaml"); },
                   "right: missing");
  ExpectInputError([&] { ParseStereoCalib(left + "baseline: 0.1\nbaseline_mm: 100\n", "calib.yaml"); },
                   "calib.yaml:3: baseline_mm: unknown key");
}

struct DepthAgreement {
  size_t valid = 0, truth = 0;
  double within_3_sigma = 0;  // of the pixels valid in both: |z - z_true| <= 3 sigma_z(z_true) + 2 mm
  double median_relative = 0;  // median |z - z_true| / z_true
};

DepthAgreement Compare(const StereoRig& rig, const cv::Mat& depth, const cv::Mat& truth, double sigma_d) {
  DepthAgreement a;
  std::vector<double> rel;
  size_t close = 0;
  for (int y = 0; y < truth.rows; ++y)
    for (int x = 0; x < truth.cols; ++x) {
      const double t = truth.at<float>(y, x), z = depth.at<float>(y, x);
      a.truth += t > 0;
      if (!(t > 0 && z > 0)) continue;
      ++a.valid;
      rel.push_back(std::abs(z - t) / t);
      close += std::abs(z - t) <= 3 * rig.DepthSigma(t, sigma_d) + 0.002;
    }
  if (!rel.empty()) {
    std::nth_element(rel.begin(), rel.begin() + static_cast<long>(rel.size() / 2), rel.end());
    a.median_relative = rel[rel.size() / 2];
    a.within_3_sigma = static_cast<double>(close) / static_cast<double>(a.valid);
  }
  return a;
}

// Views of the synthetic room along its loop, left and right rendered 12 cm apart with 2 grey levels
// of image noise.
class StereoDepthTest : public ::testing::Test {
 protected:
  void Render(double t, cv::Mat* left, cv::Mat* right, cv::Mat* truth) {
    const synth::Scene scene = synth::Scene::Make(options_.seed);
    const synth::Trajectory trajectory(options_);
    const Eigen::Isometry3d world_from_left = trajectory.WorldFromCam(t);
    cv::Mat unused;
    synth::RenderFrame(scene, camera_, world_from_left, left, truth);
    synth::RenderFrame(scene, camera_, world_from_left * RightFromLeft(0.12).inverse(), right, &unused);
    synth::AddImageNoise(left, 2.0, 1, static_cast<int>(t * 30), 0);
    synth::AddImageNoise(right, 2.0, 1, static_cast<int>(t * 30), 1);
  }
  synth::SynthOptions options_;
  Intrinsics camera_ = Intrinsics::Of(640, 480, 525, 525, 319.5, 239.5);
};

TEST_F(StereoDepthTest, SemiGlobalMatchingAgreesWithTheRayCastDepthWithinTheNoiseModel) {
  const StereoRig rig = MakeStereoRig(camera_, camera_, RightFromLeft(0.12), "test");
  StereoOptions o;
  for (const double t : {0.0, 5.0, 12.5}) {
    cv::Mat left, right, truth;
    Render(t, &left, &right, &truth);
    const StereoFrame f = ComputeStereoDepth(rig, o, left, right);
    ASSERT_EQ(f.depth.size(), truth.size());
    ASSERT_EQ(f.confidence.type(), CV_8UC1);
    const DepthAgreement a = Compare(rig, f.depth, truth, o.disparity_sigma);
    std::cerr << "t=" << t << " s: coverage " << static_cast<double>(a.valid) / a.truth << ", within 3 sigma "
              << a.within_3_sigma << ", median relative error " << a.median_relative << "\n";
    EXPECT_GE(static_cast<double>(a.valid) / a.truth, 0.85) << "t=" << t;
    EXPECT_GE(a.within_3_sigma, 0.9) << "t=" << t;
    EXPECT_LE(a.median_relative, 0.01) << "t=" << t;
    // Confidence is 0 exactly where there is no depth.
    EXPECT_EQ(cv::countNonZero(f.confidence), cv::countNonZero(f.depth)) << "t=" << t;
  }
}

TEST_F(StereoDepthTest, SparseMatchingGivesAccurateDepthAtKeypoints) {
  const StereoRig rig = MakeStereoRig(camera_, camera_, RightFromLeft(0.12), "test");
  StereoOptions o;
  o.method = "sparse";
  o.sparse_radius = 0;  // the keypoints' own pixels only
  for (const double t : {0.0, 5.0, 12.5}) {
    cv::Mat left, right, truth;
    Render(t, &left, &right, &truth);
    const StereoFrame f = ComputeStereoDepth(rig, o, left, right);
    const DepthAgreement a = Compare(rig, f.depth, truth, o.disparity_sigma);
    std::cerr << "t=" << t << " s: " << a.valid << " keypoints with depth, within 3 sigma " << a.within_3_sigma
              << ", median relative error " << a.median_relative << "\n";
    EXPECT_GE(a.valid, 300u) << "t=" << t;
    EXPECT_GE(a.within_3_sigma, 0.8) << "t=" << t;
    EXPECT_LE(a.median_relative, 0.01) << "t=" << t;
  }
}

}  // namespace
}  // namespace recon
