#include "tests/registration/matching_support.h"

#include <gtest/gtest.h>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <sstream>

#include "pipeline/eval/interpolate.h"

namespace recon::test {
namespace {

// Pixel distance between b's keypoint and a's feature moved by b_from_a and projected (inf if behind).
double Residual(const FrameFeatures& a, const FrameFeatures& b, const Match& m, const Eigen::Isometry3d& b_from_a,
                const Intrinsics& K) {
  const Eigen::Vector3d p = b_from_a * a.points[m.a].cast<double>();
  const Keypoint& kb = b.keypoints[m.b];
  if (!(p.z() > 0)) return std::numeric_limits<double>::infinity();
  return (K.Project(p) - Eigen::Vector2d(kb.x, kb.y)).norm();
}

// Matches split by a reference pose. A match of a feature with depth is an inlier when it lands
// within kInlierPx * 1.2^octave of its partner: keypoints of pyramid level o are located to within
// 1.2^o px (the sigma of ORB-SLAM's chi-square tests, Mur-Artal et al. 2015). Without depth a match
// cannot be judged.
struct Verdict {
  std::set<std::pair<int, int>> inliers;
  int outliers = 0, unjudged = 0;
  int Judged() const { return static_cast<int>(inliers.size()) + outliers; }
};

Verdict Judge(const std::vector<Match>& matches, const FrameFeatures& a, const FrameFeatures& b,
              const Eigen::Isometry3d& b_from_a, const Intrinsics& K) {
  const double scale = OrbOptions().scale_factor;
  Verdict v;
  for (const Match& m : matches) {
    if (!a.has_depth[m.a]) {
      ++v.unjudged;
    } else if (Residual(a, b, m, b_from_a, K) < kInlierPx * std::pow(scale, b.keypoints[m.b].octave)) {
      v.inliers.insert({m.a, m.b});
    } else {
      ++v.outliers;
    }
  }
  return v;
}

// TUM's mocap poses of two frames 33 ms apart disagree with the images by 0.1-0.7 deg and 1-8 mm
// (1-4 px systematic offsets, up to 7 px on some pairs): judged with them directly, a third to all
// of a pair's true matches can count as false. So the reference is the ground truth corrected by an
// iterative PnP started at it, on the brute-force matches (not the window ones) that it already
// explains within 8, then 5, then 3 px. The correction is checked to stay within GT-noise size.
Eigen::Isometry3d CorrectedGroundTruth(const FrameFeatures& a, const FrameFeatures& b,
                                       const std::vector<Match>& matches, const Eigen::Isometry3d& gt,
                                       const Intrinsics& K) {
  const cv::Matx33d camera(K.fx, 0, K.cx, 0, K.fy, K.cy, 0, 0, 1);
  Eigen::Isometry3d pose = gt;
  for (double px : {8.0, 5.0, 3.0}) {
    std::vector<cv::Point3d> object;
    std::vector<cv::Point2d> image;
    for (const Match& m : matches) {
      if (!a.has_depth[m.a] || !(Residual(a, b, m, pose, K) < px)) continue;
      object.emplace_back(a.points[m.a].x(), a.points[m.a].y(), a.points[m.a].z());
      image.emplace_back(b.keypoints[m.b].x, b.keypoints[m.b].y);
    }
    if (object.size() < 20) break;
    const Eigen::AngleAxisd aa(pose.linear());
    const Eigen::Vector3d r = aa.angle() * aa.axis(), t = pose.translation();
    cv::Vec3d rvec(r.x(), r.y(), r.z()), tvec(t.x(), t.y(), t.z());
    cv::solvePnP(object, image, camera, cv::noArray(), rvec, tvec, true, cv::SOLVEPNP_ITERATIVE);
    const Eigen::Vector3d axis(rvec[0], rvec[1], rvec[2]);
    pose = Eigen::Isometry3d::Identity();
    if (axis.norm() > 0) pose.linear() = Eigen::AngleAxisd(axis.norm(), axis.normalized()).toRotationMatrix();
    pose.translation() = Eigen::Vector3d(tvec[0], tvec[1], tvec[2]);
  }
  const Eigen::Isometry3d change = pose * gt.inverse();
  EXPECT_LT(Eigen::AngleAxisd(change.linear()).angle(), 1.5 * M_PI / 180);
  EXPECT_LT(change.translation().norm(), 0.015);
  return pose;
}

bool SortedByA(const std::vector<Match>& m) {
  return std::is_sorted(m.begin(), m.end(), [](const Match& x, const Match& y) { return x.a < y.a; });
}

}  // namespace

std::vector<TumPair> ReadAssociations(const std::filesystem::path& dir) {
  std::ifstream list(dir / "associations.txt");
  EXPECT_TRUE(list.good()) << "cannot read " << (dir / "associations.txt");
  std::vector<TumPair> out;
  for (std::string line; std::getline(list, line);) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream fields(line);
    TumPair p;
    double t_depth = 0;
    if (fields >> p.t >> p.rgb >> t_depth >> p.depth) out.push_back(p);
  }
  return out;
}

std::vector<TumPair> AssociateLists(const std::filesystem::path& dir) {
  const auto read = [&](const char* name) {
    std::ifstream list(dir / name);
    EXPECT_TRUE(list.good()) << "cannot read " << (dir / name);
    std::vector<std::pair<double, std::string>> rows;
    for (std::string line; std::getline(list, line);) {
      if (line.empty() || line[0] == '#') continue;
      std::istringstream fields(line);
      std::pair<double, std::string> row;
      if (fields >> row.first >> row.second) rows.push_back(row);
    }
    return rows;
  };
  const auto rgb = read("rgb.txt"), depth = read("depth.txt");
  std::vector<TumPair> out;
  for (const auto& [t, image] : rgb) {
    const auto nearest = std::min_element(depth.begin(), depth.end(), [t = t](const auto& x, const auto& y) {
      return std::abs(x.first - t) < std::abs(y.first - t);
    });
    if (nearest != depth.end() && std::abs(nearest->first - t) <= 0.02) out.push_back({t, image, nearest->second});
  }
  return out;
}

PosedFeatures LoadPosedFeatures(const std::filesystem::path& dir, const TumPair& pair, const Intrinsics& raw,
                                const std::vector<StampedPose>& gt) {
  cv::Mat bgr = cv::imread((dir / pair.rgb).string(), cv::IMREAD_COLOR);
  const cv::Mat depth_raw = cv::imread((dir / pair.depth).string(), cv::IMREAD_UNCHANGED);
  if (bgr.empty() || depth_raw.type() != CV_16UC1) {
    ADD_FAILURE() << "cannot read " << pair.rgb << " / " << pair.depth << " under " << dir;
    return {};
  }
  cv::Mat depth_m;
  depth_raw.convertTo(depth_m, CV_32F, 1.0 / 5000);
  if (raw.HasDistortion()) {
    const cv::Matx33d camera(raw.fx, 0, raw.cx, 0, raw.fy, raw.cy, 0, 0, 1);
    cv::Mat map_x, map_y, bgr_u, depth_u;
    cv::initUndistortRectifyMap(camera, cv::Mat(raw.dist), cv::Mat(), camera, bgr.size(), CV_32FC1, map_x, map_y);
    cv::remap(bgr, bgr_u, map_x, map_y, cv::INTER_LINEAR, cv::BORDER_CONSTANT);
    cv::remap(depth_m, depth_u, map_x, map_y, cv::INTER_NEAREST, cv::BORDER_CONSTANT);
    bgr = bgr_u, depth_m = depth_u;
  }
  PosedFeatures f;
  f.features = ExtractOrb(bgr, depth_m, raw.Undistorted(), OrbOptions());
  const auto pose = InterpolatePose(gt, pair.t, 0.1);
  EXPECT_TRUE(pose.has_value()) << "no ground truth at " << pair.t;
  if (pose) f.world_from_cam = *pose;
  return f;
}

void CheckWindowOnPair(const PosedFeatures& fa, const PosedFeatures& fb, const Intrinsics& K, const std::string& label,
                       const PairLimits& limits, MatchTally* tally) {
  const MatchOptions options;
  const FrameFeatures &a = fa.features, &b = fb.features;
  const Eigen::Isometry3d b_from_a_gt = fb.world_from_cam.inverse() * fa.world_from_cam;

  const std::vector<Match> brute = MatchBruteForce(a, b, options);
  const std::vector<Match> window = MatchInWindow(a, b, b_from_a_gt, K, 15, options);
  EXPECT_GE(brute.size(), limits.min_brute_matches) << label;
  EXPECT_TRUE(SortedByA(brute));
  EXPECT_TRUE(SortedByA(window));
  for (const Match& m : brute) ASSERT_LE(m.distance, options.max_distance);
  for (const Match& m : window) ASSERT_LE(m.distance, options.max_distance);

  const Eigen::Isometry3d b_from_a = CorrectedGroundTruth(a, b, brute, b_from_a_gt, K);
  const Verdict vb = Judge(brute, a, b, b_from_a, K), vw = Judge(window, a, b, b_from_a, K);
  EXPECT_EQ(vw.unjudged, 0);  // the window matcher never matches a feature without depth
  size_t shared = 0;
  for (const auto& m : vb.inliers) shared += vw.inliers.count(m);
  int raw = 0;  // the brief's plain rule for comparison: raw ground truth, 5 px at every octave
  for (const Match& m : window) raw += Residual(a, b, m, b_from_a_gt, K) >= kInlierPx;
  std::printf("pair %s: brute force %zu matches (%d without depth), %zu inliers, %d false; window %zu matches, "
              "%zu inliers, %d false (raw GT, 5 px: %d); %zu of %zu brute-force inliers kept\n",
              label.c_str(), brute.size(), vb.unjudged, vb.inliers.size(), vb.outliers, window.size(),
              vw.inliers.size(), vw.outliers, raw, shared, vb.inliers.size());
  EXPECT_GE(vw.inliers.size(), vb.inliers.size()) << label;
  EXPECT_GE(shared, limits.min_inliers_kept * vb.inliers.size()) << label;
  EXPECT_GE(vw.inliers.size(), limits.min_window_inliers) << label;
  EXPECT_LE(vw.outliers, limits.max_window_false * vw.Judged()) << label;  // per pair with some slack
  tally->brute_judged += vb.Judged(), tally->brute_false += vb.outliers;
  tally->window_judged += vw.Judged(), tally->window_false += vw.outliers;
  tally->raw_judged += static_cast<int>(window.size()), tally->raw_false += raw;
}

void PrintTally(const std::string& tag, const MatchTally& t) {
  std::printf("%s false-match rate: brute force %d/%d = %.2f%%, window %d/%d = %.2f%% (raw GT at 5 px: %.2f%%)\n",
              tag.c_str(), t.brute_false, t.brute_judged, 100.0 * t.brute_false / t.brute_judged, t.window_false,
              t.window_judged, 100.0 * t.window_false / t.window_judged, 100.0 * t.raw_false / t.raw_judged);
}

}  // namespace recon::test
