// ORB extraction in three steps: oFAST candidates on the pyramid (OpenCV's ORB, Harris-ranked, 3x the
// wanted count), grid bucketing so that texture-rich regions cannot take every slot (the spread that
// ORB-SLAM gets from its per-cell detection, Mur-Artal et al. 2015 sec. III-A), then rBRIEF descriptors
// for the kept keypoints only. (The result's cache blob is pipeline/core/features_blob.cc.)
#include "stages/features/orb_features.h"

#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <stdexcept>

#include "pipeline/core/hamming.h"  // kDescriptorBytes

namespace recon {

void OrbOptions::Describe(OptionVisitor& v) {
  v.Field("max_features", &max_features, Range(1, 100000).Doc("keypoints per frame"));
  v.Field("levels", &levels, Range(1, 16).Doc("pyramid levels"));
  v.Field("scale_factor", &scale_factor, Range(1, 2).OpenMin().Doc("scale between pyramid levels, > 1"));
  v.Field("fast_threshold", &fast_threshold, Range(1, 254).Doc("FAST threshold, intensity units (0..255)"));
  v.Field("edge_threshold", &edge_threshold, Range(15, 128).Doc("border without keypoints, px (>= patch radius 15)"));
  v.Field("grid_cols", &grid_cols, Range(1, 64).Doc("bucketing grid columns (cells)"));
  v.Field("grid_rows", &grid_rows, Range(1, 64).Doc("bucketing grid rows (cells)"));
  v.Field("min_depth", &min_depth, Range(0, 1000).Doc("m, nearer keypoint depth counts as missing"));
  v.Field("max_depth", &max_depth, Range(0, 1000).Doc("m, farther keypoint depth counts as missing"));
}

void OrbOptions::Check() const {
  CheckSpecs(*this);
  if (!(max_depth > min_depth)) throw OptionError("max_depth", "must be greater than min_depth (m)");
}

namespace {

constexpr int kPatchSize = 31;         // rBRIEF patch side, px (Rublee et al. 2011)
constexpr int kCandidateFactor = 3;    // candidates detected per wanted keypoint, before bucketing

cv::Mat ToGrey(const cv::Mat& image) {
  if (image.depth() != CV_8U) throw std::invalid_argument("ExtractOrb: colour image must be 8-bit");
  cv::Mat grey;
  switch (image.channels()) {
    case 1: return image;
    case 3: cv::cvtColor(image, grey, cv::COLOR_BGR2GRAY); return grey;
    case 4: cv::cvtColor(image, grey, cv::COLOR_BGRA2GRAY); return grey;
    default: throw std::invalid_argument("ExtractOrb: colour image must have 1, 3 or 4 channels");
  }
}

// Candidate indices ordered strongest first; equal responses keep the detector's order.
std::vector<int> ByResponse(const std::vector<cv::KeyPoint>& kps, std::vector<int> idx) {
  std::stable_sort(idx.begin(), idx.end(), [&](int l, int r) { return kps[l].response > kps[r].response; });
  return idx;
}

// Chooses up to `budget` candidates spread over a cols x rows grid by water-filling: every cell
// gets the same share L, or all it has when it has fewer; the share is the largest L that fits the
// budget, and the slots left over (fewer than the cells still holding candidates) go to those cells'
// next candidates by response. A cell thus never exceeds its fair share by more than one.
std::vector<int> BucketKeypoints(const std::vector<cv::KeyPoint>& kps, int width, int height, int cols, int rows,
                                 int budget) {
  const int cells = cols * rows;
  std::vector<std::vector<int>> in_cell(cells);
  const double cell_w = static_cast<double>(width) / cols, cell_h = static_cast<double>(height) / rows;
  std::vector<int> all(kps.size());
  std::iota(all.begin(), all.end(), 0);
  for (int k : ByResponse(kps, all)) {
    const int c = std::clamp(static_cast<int>(kps[k].pt.x / cell_w), 0, cols - 1);
    const int r = std::clamp(static_cast<int>(kps[k].pt.y / cell_h), 0, rows - 1);
    in_cell[r * cols + c].push_back(k);  // each cell stays ordered strongest first
  }
  budget = std::min<int>(budget, static_cast<int>(kps.size()));
  auto used = [&](int share) {
    long total = 0;
    for (const auto& cell : in_cell) total += std::min<long>(static_cast<long>(cell.size()), share);
    return total;
  };
  int share = 0;  // largest share with used(share) <= budget, by bisection (used is monotone)
  for (int hi = budget + 1; share + 1 < hi;) {
    const int mid = share + (hi - share) / 2;
    (used(mid) <= budget ? share : hi) = mid;
  }
  std::vector<int> kept, next;
  for (const auto& cell : in_cell) {
    const size_t take = std::min(cell.size(), static_cast<size_t>(share));
    kept.insert(kept.end(), cell.begin(), cell.begin() + static_cast<long>(take));
    if (cell.size() > take) next.push_back(cell[take]);
  }
  next = ByResponse(kps, next);
  const size_t extra = std::min(next.size(), static_cast<size_t>(budget) - kept.size());
  kept.insert(kept.end(), next.begin(), next.begin() + static_cast<long>(extra));
  return kept;
}

}  // namespace

FrameFeatures ExtractOrb(const cv::Mat& bgr, const cv::Mat& depth_m, const Intrinsics& K, const OrbOptions& options) {
  options.Check();
  FrameFeatures out;
  out.descriptors = cv::Mat(0, kDescriptorBytes, CV_8UC1);
  if (bgr.empty()) return out;
  if (!depth_m.empty() && (depth_m.type() != CV_32FC1 || depth_m.size() != bgr.size()))
    throw std::invalid_argument("ExtractOrb: depth must be CV_32FC1 of the colour image's size");
  out.width = bgr.cols;
  out.height = bgr.rows;
  const cv::Mat grey = ToGrey(bgr);

  // Only levels that can hold a keypoint inside their border: OpenCV's pyramid fails on levels that
  // round to nothing (tiny images), and such levels would yield no keypoints anyway.
  const double min_side = 2.0 * options.edge_threshold + 1;
  int levels = 0;
  while (levels < options.levels && std::min(grey.cols, grey.rows) / std::pow(options.scale_factor, levels) >= min_side)
    ++levels;
  if (levels == 0) return out;
  cv::Ptr<cv::ORB> orb = cv::ORB::create(options.max_features * kCandidateFactor,
                                         static_cast<float>(options.scale_factor), levels,
                                         options.edge_threshold, 0, 2, cv::ORB::HARRIS_SCORE, kPatchSize,
                                         options.fast_threshold);
  std::vector<cv::KeyPoint> candidates;
  orb->detect(grey, candidates);
  const std::vector<int> chosen =
      BucketKeypoints(candidates, grey.cols, grey.rows, options.grid_cols, options.grid_rows, options.max_features);
  std::vector<cv::KeyPoint> kept;
  kept.reserve(chosen.size());
  for (int k : chosen) kept.push_back(candidates[k]);
  // Grouped by level (strongest first within one) as OpenCV's compute() would regroup them anyway.
  std::stable_sort(kept.begin(), kept.end(), [](const cv::KeyPoint& l, const cv::KeyPoint& r) {
    return l.octave != r.octave ? l.octave < r.octave : l.response > r.response;
  });
  cv::Mat descriptors;
  if (!kept.empty()) orb->compute(grey, kept, descriptors);
  if (kept.empty() || descriptors.empty()) return out;

  const size_t n = kept.size();
  out.descriptors = descriptors;
  out.keypoints.resize(n);
  out.points.assign(n, Eigen::Vector3f::Zero());
  out.has_depth.assign(n, 0);
  for (size_t k = 0; k < n; ++k) {
    const cv::KeyPoint& kp = kept[k];
    out.keypoints[k] = {kp.pt.x, kp.pt.y, kp.size, kp.angle, kp.response, kp.octave};
    if (depth_m.empty()) continue;
    const int col = std::clamp(static_cast<int>(std::lround(kp.pt.x)), 0, depth_m.cols - 1);
    const int row = std::clamp(static_cast<int>(std::lround(kp.pt.y)), 0, depth_m.rows - 1);
    const float z = depth_m.at<float>(row, col);
    // Written so that NaN fails every comparison and counts as missing.
    if (!(z > 0 && z >= options.min_depth && z <= options.max_depth)) continue;
    out.points[k] = K.Backproject(kp.pt.x, kp.pt.y, z).cast<float>();
    out.has_depth[k] = 1;
  }
  return out;
}

}  // namespace recon
