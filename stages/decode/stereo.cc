#include "stages/decode/stereo.h"

#include <fmt/format.h>
#include <opencv2/calib3d.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <vector>

#include "pipeline/core/error.h"

namespace recon {

void StereoOptions::Describe(OptionVisitor& v) {
  v.Field("method", &method,
          OneOf({"sgbm", "sparse"}).Doc("depth from the pair: sgbm (dense semi-global matching) | sparse (ORB matches "
                                        "along the rectified rows, sub-pixel by block matching)"));
  v.Field("min_depth", &min_depth, Range(0.05, 100).Doc("m, the nearest depth searched: sets the disparity range f b / min_depth"));
  v.Field("block_size", &block_size, Range(3, 21).Doc("px, odd: SGBM's matching block"));
  v.Field("uniqueness", &uniqueness, Range(0, 100).Doc("%: the best match must beat the second best by this margin"));
  v.Field("lr_max_diff", &lr_max_diff, Range(-1, 64).Doc("px: left-right consistency check of SGBM (-1 = off)"));
  v.Field("speckle_window", &speckle_window, Range(0, 10000).Doc("px: disparity blobs smaller than this are removed (0 = off)"));
  v.Field("speckle_range", &speckle_range, Range(1, 64).Doc("px: disparity variation allowed within one blob"));
  v.Field("disparity_sigma", &disparity_sigma,
          Range(0.01, 10).Doc("px: disparity noise of the stereo depth noise model, sigma_z = z^2 sigma_d / (f b)"));
  v.Field("refine_corners", &refine_corners,
          Any().Doc("sgbm: the corners take the sparse matcher's sub-pixel disparity where the two agree within 1 px"));
  v.Field("sparse_features", &sparse_features, Range(100, 100000).Doc("sparse: ORB keypoints per image"));
  v.Field("sparse_radius", &sparse_radius, Range(0, 10).Doc("sparse: px, each matched keypoint's depth covers this radius"));
}

void StereoOptions::Check() const {
  CheckSpecs(*this);
  if (block_size % 2 == 0) throw OptionError("block_size", fmt::format("must be odd, not {}", block_size));
}

namespace {

cv::Matx33d CameraMatrix(const Intrinsics& k) { return {k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1}; }
cv::Mat DistCoeffs(const Intrinsics& k) {
  return (cv::Mat_<double>(1, 5) << k.dist[0], k.dist[1], k.dist[2], k.dist[3], k.dist[4]);
}

cv::Mat Grey(const cv::Mat& img) {
  if (img.channels() == 1) return img;
  cv::Mat g;
  cv::cvtColor(img, g, cv::COLOR_BGR2GRAY);
  return g;
}

// A local consistency measure of a disparity map: 255 * (valid 8-neighbours within 1 px) / 8.
cv::Mat DisparityConfidence(const cv::Mat& disp /* CV_32FC1, <= 0 invalid */) {
  cv::Mat conf(disp.size(), CV_8UC1, cv::Scalar(0));
  for (int y = 0; y < disp.rows; ++y) {
    const float* row = disp.ptr<float>(y);
    uint8_t* out = conf.ptr<uint8_t>(y);
    for (int x = 0; x < disp.cols; ++x) {
      const float d = row[x];
      if (!(d > 0)) continue;
      int agree = 0;
      for (int dy = -1; dy <= 1; ++dy) {
        const int yy = y + dy;
        if (yy < 0 || yy >= disp.rows) continue;
        const float* r = disp.ptr<float>(yy);
        for (int dx = -1; dx <= 1; ++dx) {
          const int xx = x + dx;
          if ((dx == 0 && dy == 0) || xx < 0 || xx >= disp.cols) continue;
          if (r[xx] > 0 && std::abs(r[xx] - d) <= 1.0f) ++agree;
        }
      }
      out[x] = static_cast<uint8_t>(std::max(1, (255 * agree + 4) / 8));  // valid pixels are never 0
    }
  }
  return conf;
}

cv::Mat SgbmDisparity(const StereoRig& rig, const StereoOptions& o, const cv::Mat& left, const cv::Mat& right) {
  const int bs = o.block_size;
  const int channels = 1;
  // P1, P2: the smoothness penalties for disparity changes of 1 and of more than 1 px, in the
  // proportions OpenCV's documentation recommends (8 and 32 times the block's pixel count).
  auto sgbm = cv::StereoSGBM::create(0, StereoDisparities(rig, o), bs, 8 * channels * bs * bs, 32 * channels * bs * bs,
                                     o.lr_max_diff, 63, o.uniqueness, o.speckle_window, o.speckle_range,
                                     cv::StereoSGBM::MODE_SGBM_3WAY);
  // SGBM leaves the left strip as wide as the disparity range without a result (its search would
  // leave the right image); both images padded on the left by that much, every left pixel whose
  // match lies inside the right image is searched. (The padding is black: a pixel the right camera
  // does not see finds no unique match there.)
  const int pad = StereoDisparities(rig, o);
  cv::Mat lp, rp;
  cv::copyMakeBorder(left, lp, 0, 0, pad, 0, cv::BORDER_CONSTANT, cv::Scalar(0));
  cv::copyMakeBorder(right, rp, 0, 0, pad, 0, cv::BORDER_CONSTANT, cv::Scalar(0));
  cv::Mat disp16;
  sgbm->compute(lp, rp, disp16);
  cv::Mat disp;
  disp16(cv::Rect(pad, 0, left.cols, left.rows)).convertTo(disp, CV_32F, 1.0 / 16.0);  // 4 fractional bits; invalid < 0
  return disp;
}

// Sparse stereo as in ORB-SLAM2 (Mur-Artal & Tardos, 2017): each left ORB keypoint is matched to the
// right keypoints on its row band by descriptor distance, refined to sub-pixel by block matching
// (sum of absolute differences) along the row with a parabola through the best three offsets, and
// matches whose block distance is far above the median are dropped.
cv::Mat SparseDisparity(const StereoRig& rig, const StereoOptions& o, const cv::Mat& left, const cv::Mat& right) {
  auto orb = cv::ORB::create(o.sparse_features, 1.2f, 8);
  std::vector<cv::KeyPoint> kl, kr;
  cv::Mat dl, dr;
  orb->detectAndCompute(left, cv::noArray(), kl, dl);
  orb->detectAndCompute(right, cv::noArray(), kr, dr);
  cv::Mat disp(left.size(), CV_32FC1, cv::Scalar(-1));
  if (kl.empty() || kr.empty()) return disp;
  // Right keypoints by row: each listed on every row its scale-dependent band covers.
  std::vector<std::vector<int>> rows(static_cast<size_t>(left.rows));
  for (size_t j = 0; j < kr.size(); ++j) {
    const float r = 2.0f * std::pow(1.2f, static_cast<float>(kr[j].octave));
    const int y0 = std::max(0, static_cast<int>(std::floor(kr[j].pt.y - r)));
    const int y1 = std::min(left.rows - 1, static_cast<int>(std::ceil(kr[j].pt.y + r)));
    for (int y = y0; y <= y1; ++y) rows[static_cast<size_t>(y)].push_back(static_cast<int>(j));
  }
  const float max_d = static_cast<float>(rig.rectified.fx * rig.baseline / o.min_depth);
  const int kHammingMax = 75;  // between ORB-SLAM's strict (50) and loose (100) thresholds
  const int w = 5;             // the block is 11 x 11
  struct Match {
    int i;
    float disparity;
    int sad;
  };
  std::vector<Match> matches;
  for (size_t i = 0; i < kl.size(); ++i) {
    const cv::KeyPoint& p = kl[i];
    const int y = static_cast<int>(std::lround(p.pt.y));
    if (y < 0 || y >= left.rows) continue;
    int best = 256, best_j = -1;
    for (int j : rows[static_cast<size_t>(y)]) {
      const cv::KeyPoint& q = kr[static_cast<size_t>(j)];
      if (std::abs(q.octave - p.octave) > 1) continue;
      const float d = p.pt.x - q.pt.x;
      if (d < 0 || d > max_d) continue;
      const int h = cv::norm(dl.row(static_cast<int>(i)), dr.row(j), cv::NORM_HAMMING);
      if (h < best) best = h, best_j = j;
    }
    if (best_j < 0 || best > kHammingMax) continue;
    // Sub-pixel: SAD of the left block against right blocks at offsets -w..w from the match.
    const int xl = static_cast<int>(std::lround(p.pt.x));
    const int xr0 = static_cast<int>(std::lround(kr[static_cast<size_t>(best_j)].pt.x));
    if (y - w < 0 || y + w >= left.rows || xl - w < 0 || xl + w >= left.cols || xr0 - 2 * w < 0 ||
        xr0 + 2 * w >= right.cols)
      continue;
    const cv::Mat block = left(cv::Rect(xl - w, y - w, 2 * w + 1, 2 * w + 1));
    std::vector<int> sad(static_cast<size_t>(2 * w + 1));
    int best_sad = INT32_MAX, best_k = 0;
    for (int k = -w; k <= w; ++k) {
      const cv::Mat other = right(cv::Rect(xr0 + k - w, y - w, 2 * w + 1, 2 * w + 1));
      const int s = static_cast<int>(cv::norm(block, other, cv::NORM_L1));
      sad[static_cast<size_t>(k + w)] = s;
      if (s < best_sad) best_sad = s, best_k = k;
    }
    if (best_k == -w || best_k == w) continue;  // the minimum is at the edge: no parabola
    const double s0 = sad[static_cast<size_t>(best_k + w - 1)], s1 = sad[static_cast<size_t>(best_k + w)],
                 s2 = sad[static_cast<size_t>(best_k + w + 1)];
    const double denom = 2.0 * (s0 + s2 - 2.0 * s1);
    if (denom <= 0) continue;
    const double delta = (s0 - s2) / denom;
    if (std::abs(delta) > 1) continue;
    const float d = static_cast<float>(xl - (xr0 + best_k + delta));
    if (d <= 0 || d > max_d) continue;
    matches.push_back({static_cast<int>(i), d, best_sad});
  }
  if (matches.empty()) return disp;
  std::vector<int> sads;
  for (const Match& m : matches) sads.push_back(m.sad);
  std::nth_element(sads.begin(), sads.begin() + static_cast<long>(sads.size() / 2), sads.end());
  const double limit = 1.5 * 1.4 * sads[sads.size() / 2];
  const int r = o.sparse_radius;
  for (const Match& m : matches) {
    if (m.sad > limit) continue;
    const cv::Point2f& pt = kl[static_cast<size_t>(m.i)].pt;
    const int cx = static_cast<int>(std::lround(pt.x)), cy = static_cast<int>(std::lround(pt.y));
    for (int dy = -r; dy <= r; ++dy)
      for (int dx = -r; dx <= r; ++dx) {
        const int x = cx + dx, y = cy + dy;
        if (x < 0 || y < 0 || x >= disp.cols || y >= disp.rows || dx * dx + dy * dy > r * r) continue;
        float& out = disp.at<float>(y, x);
        out = std::max(out, m.disparity);  // the nearer surface where two keypoints' discs overlap
      }
  }
  return disp;
}

}  // namespace

double StereoRig::DepthSigma(double z, double disparity_sigma) const {
  return z * z * disparity_sigma / (rectified.fx * baseline);
}

std::string StereoRig::KeyText() const {
  std::string s = "left " + left.KeyText() + "|right " + right.KeyText() + "|right_from_left";
  const Eigen::Matrix4d T = right_from_left.matrix();
  for (int i = 0; i < 12; ++i) s += fmt::format(";{:.17g}", T(i / 4, i % 4));
  return s;
}

StereoRig MakeStereoRig(const Intrinsics& left, const Intrinsics& right, const Eigen::Isometry3d& right_from_left,
                        const std::string& source) {
  if (left.width != right.width || left.height != right.height)
    throw InputError(fmt::format("{}: the left camera is {}x{} but the right one {}x{}; a stereo pair needs images "
                                 "of one size",
                                 source, left.width, left.height, right.width, right.height));
  StereoRig rig;
  rig.left = left;
  rig.right = right;
  rig.right_from_left = right_from_left;
  // The left camera's centre seen from the right camera: the baseline vector.
  const Eigen::Vector3d t = right_from_left.translation();
  const double b = t.norm();
  if (!(b > 0))
    throw InputError(fmt::format("{}: the baseline (the distance between the two cameras) is {} m; it must be "
                                 "positive",
                                 source, b));
  if (std::abs(t.x()) < 0.7 * b)
    throw InputError(fmt::format("{}: the baseline ({:.4f}, {:.4f}, {:.4f}) m is not along the left camera's x axis; "
                                 "recon rectifies side-by-side pairs only",
                                 source, t.x(), t.y(), t.z()));
  if (t.x() > 0)
    throw InputError(fmt::format("{}: the right camera is to the left of the left one (right_from_left translation "
                                 "x = {:.4f} m > 0): left and right are swapped",
                                 source, t.x()));
  const bool parallel = right_from_left.linear().isApprox(Eigen::Matrix3d::Identity(), 1e-12) &&
                        std::abs(t.y()) < 1e-12 && std::abs(t.z()) < 1e-12;
  const bool same = left.fx == right.fx && left.fy == right.fy && left.cx == right.cx && left.cy == right.cy;
  if (parallel && same && !left.HasDistortion() && !right.HasDistortion()) {
    rig.rectified = left;
    rig.baseline = b;
    rig.needs_remap = false;
    return rig;
  }
  cv::Mat R(3, 3, CV_64F), T(3, 1, CV_64F);
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) R.at<double>(r, c) = right_from_left.linear()(r, c);
    T.at<double>(r) = t(r);
  }
  cv::Mat R1, R2, P1, P2, Q;
  const cv::Size size(left.width, left.height);
  cv::stereoRectify(CameraMatrix(left), DistCoeffs(left), CameraMatrix(right), DistCoeffs(right), size, R, T, R1, R2, P1,
                    P2, Q, cv::CALIB_ZERO_DISPARITY, 0, size);
  rig.rectified = Intrinsics::Of(left.width, left.height, P1.at<double>(0, 0), P1.at<double>(1, 1),
                                 P1.at<double>(0, 2), P1.at<double>(1, 2));
  rig.baseline = -P2.at<double>(0, 3) / P2.at<double>(0, 0);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) rig.rect_from_left(r, c) = R1.at<double>(r, c);
  if (!(rig.baseline > 0) || !(rig.rectified.fx > 0))
    throw InputError(source + ": the stereo calibration does not rectify (OpenCV's stereoRectify gave no positive "
                              "baseline); check right_from_left");
  cv::initUndistortRectifyMap(CameraMatrix(left), DistCoeffs(left), R1, P1, size, CV_32FC1, rig.map_lx, rig.map_ly);
  cv::initUndistortRectifyMap(CameraMatrix(right), DistCoeffs(right), R2, P2, size, CV_32FC1, rig.map_rx, rig.map_ry);
  return rig;
}

int StereoDisparities(const StereoRig& rig, const StereoOptions& o) {
  const double d = rig.rectified.fx * rig.baseline / o.min_depth;
  int n = static_cast<int>(std::ceil(d / 16.0)) * 16;
  const int cap = std::max(16, (rig.rectified.width - o.block_size) / 16 * 16);
  return std::clamp(n, 16, cap);
}

StereoFrame ComputeStereoDepth(const StereoRig& rig, const StereoOptions& o, const cv::Mat& left,
                               const cv::Mat& right) {
  StereoFrame out;
  cv::Mat l = left, r = right;
  if (rig.needs_remap) {
    cv::remap(left, l, rig.map_lx, rig.map_ly, cv::INTER_LINEAR, cv::BORDER_CONSTANT);
    cv::remap(right, r, rig.map_rx, rig.map_ry, cv::INTER_LINEAR, cv::BORDER_CONSTANT);
  }
  if (l.channels() == 1) cv::cvtColor(l, out.colour, cv::COLOR_GRAY2BGR);
  else out.colour = l;
  const cv::Mat gl = Grey(l), gr = Grey(r);
  cv::Mat disp;
  if (o.method == "sparse") {
    disp = SparseDisparity(rig, o, gl, gr);
    out.confidence = cv::Mat(disp.size(), CV_8UC1, cv::Scalar(0));
  } else {
    disp = SgbmDisparity(rig, o, gl, gr);
    out.confidence = DisparityConfidence(disp);
    if (o.refine_corners) {
      // Semi-global matching smooths the disparity and locks it towards whole pixels; at the corners
      // (where the features are) the sparse matcher's sub-pixel disparity is the better one. Where
      // the two agree within a pixel, or SGBM has none, the corner takes the sparse disparity; where
      // they disagree, one of them matched the wrong place and the pixel gets no depth.
      const cv::Mat sparse = SparseDisparity(rig, o, gl, gr);
      for (int y = 0; y < disp.rows; ++y) {
        const float* s = sparse.ptr<float>(y);
        float* d = disp.ptr<float>(y);
        uint8_t* c = out.confidence.ptr<uint8_t>(y);
        for (int x = 0; x < disp.cols; ++x) {
          if (!(s[x] > 0)) continue;
          if (!(d[x] > 0) || std::abs(d[x] - s[x]) <= 1.0f) {
            d[x] = s[x];
            c[x] = 255;
          } else {
            d[x] = -1;
            c[x] = 0;
          }
        }
      }
    }
  }
  out.depth = cv::Mat(disp.size(), CV_32FC1, cv::Scalar(0));
  const float fb = static_cast<float>(rig.rectified.fx * rig.baseline);
  for (int y = 0; y < disp.rows; ++y) {
    const float* d = disp.ptr<float>(y);
    float* z = out.depth.ptr<float>(y);
    uint8_t* c = out.confidence.ptr<uint8_t>(y);
    for (int x = 0; x < disp.cols; ++x) {
      // Less than one pixel of disparity is beyond what the pair can range.
      if (d[x] >= 1.0f) {
        z[x] = fb / d[x];
        if (o.method == "sparse") c[x] = 255;
      } else {
        c[x] = 0;
      }
    }
  }
  return out;
}

}  // namespace recon
