// Hamming matching of rBRIEF descriptors. Both matchers scan candidate pairs (i, j) in increasing i
// and keep, in the same pass, the best and second-best distance of every row i and the best row of
// every column j, so the ratio test and the mutual check cost no second scan. The window matcher only
// differs in which pairs it visits: those whose predicted position (rotate, translate and
// project each feature with its depth, u = fx x / z + cx, v = fy y / z + cy) lies within the radius.
#include "stages/registration/matching.h"

#include "pipeline/core/hamming.h"

#include <algorithm>
#include <climits>
#include <cmath>
#include <cstring>
#include <stdexcept>

namespace recon {

void MatchOptions::Describe(OptionVisitor& v) {
  v.Field("max_distance", &max_distance, Range(1, 128).Doc("largest Hamming distance accepted, bits (of 256)"));
  v.Field("ratio", &ratio, Range(0, 1).OpenMin().Doc("best / second-best distance must be below this, in (0, 1]; 1 = off"));
  v.Field("mutual", &mutual, Any().Doc("keep only matches that are each other's best"));
  v.Field("window_radius", &window_radius, Range(0, 1000).OpenMin().Doc("px, predicted-window search radius, > 0"));
  v.Field("min_matches", &min_matches, Range(3, 100000).Doc("fewer window matches: widen x2, then brute force"));
}

void MatchOptions::Check() const {
  CheckSpecs(*this);
}

namespace {


// Row-major descriptor access without cv::Mat overhead in the inner loops.
struct Rows {
  const uint8_t* data = nullptr;
  size_t step = 0;
  const uint8_t* operator[](int k) const { return data + step * static_cast<size_t>(k); }
};

Rows RowsOf(const FrameFeatures& f, const char* who) {
  const cv::Mat& d = f.descriptors;
  if (d.rows != static_cast<int>(f.keypoints.size()) || (d.rows > 0 && (d.type() != CV_8UC1 || d.cols != 32)))
    throw std::invalid_argument(std::string(who) + ": descriptors must be N x 32 CV_8UC1, one row per keypoint");
  return {d.data, d.step[0]};
}

// The result of a scan in both directions: per row (feature of a) best and second-best distance and
// the best column, per column (feature of b) the best row. Ties go to the lower index.
struct Scan {
  std::vector<int> best, second, best_col;   // per row
  std::vector<int> col_best, col_best_row;   // per column

  Scan(size_t rows, size_t cols)
      : best(rows, INT_MAX), second(rows, INT_MAX), best_col(rows, -1), col_best(cols, INT_MAX),
        col_best_row(cols, -1) {}

  std::vector<Match> Accept(const MatchOptions& o) const {
    std::vector<Match> out;
    for (size_t i = 0; i < best.size(); ++i) {
      const int j = best_col[i];
      if (j < 0 || best[i] > o.max_distance) continue;
      // Lowe's ratio test; a lone candidate (no second distance) passes it.
      if (o.ratio < 1 && second[i] != INT_MAX && !(best[i] < o.ratio * second[i])) continue;
      if (o.mutual && col_best_row[j] != static_cast<int>(i)) continue;
      out.push_back({static_cast<int>(i), j, best[i]});
    }
    return out;
  }
};

__attribute__((always_inline)) inline void ScanAll(const Rows& a, int na, const Rows& b, int nb, Scan* scan) {
  for (int i = 0; i < na; ++i) {
    const uint8_t* q = a[i];
    int best = INT_MAX, second = INT_MAX, best_j = -1;
    for (int j = 0; j < nb; ++j) {
      const int d = Hamming256(q, b[j]);
      if (d < best) {
        second = best, best = d, best_j = j;
      } else if (d < second) {
        second = d;
      }
      if (d < scan->col_best[j]) scan->col_best[j] = d, scan->col_best_row[j] = i;
    }
    scan->best[i] = best, scan->second[i] = second, scan->best_col[i] = best_j;
  }
}

void ScanAllGeneric(const Rows& a, int na, const Rows& b, int nb, Scan* scan) { ScanAll(a, na, b, nb, scan); }
__attribute__((target("popcnt"))) void ScanAllPopcnt(const Rows& a, int na, const Rows& b, int nb, Scan* scan) {
  ScanAll(a, na, b, nb, scan);
}

// A uniform grid of frame b's keypoints, cells of about the search radius, in CSR form: the
// keypoints of cell c are items[start[c] .. start[c + 1]), in increasing index, with their positions
// copied alongside (xs[t], ys[t]) so the radius test reads memory in order.
struct Grid {
  double cell = 1;
  int cols = 1, rows = 1;
  std::vector<int> start, items;
  std::vector<float> xs, ys;

  Grid(const std::vector<Keypoint>& kps, int width, int height, double cell_size) : cell(cell_size) {
    cols = std::max(1, static_cast<int>(std::ceil(width / cell)));
    rows = std::max(1, static_cast<int>(std::ceil(height / cell)));
    start.assign(static_cast<size_t>(cols) * rows + 1, 0);
    std::vector<int> cell_of(kps.size());
    for (size_t k = 0; k < kps.size(); ++k) {
      cell_of[k] = CellOf(kps[k].x, kps[k].y);
      ++start[cell_of[k] + 1];
    }
    for (size_t c = 1; c < start.size(); ++c) start[c] += start[c - 1];
    items.resize(kps.size());
    xs.resize(kps.size());
    ys.resize(kps.size());
    std::vector<int> fill(start.begin(), start.end() - 1);
    for (size_t k = 0; k < kps.size(); ++k) {
      const int t = fill[cell_of[k]]++;
      items[t] = static_cast<int>(k);
      xs[t] = kps[k].x;
      ys[t] = kps[k].y;
    }
  }
  int Col(double x) const { return std::clamp(static_cast<int>(std::floor(x / cell)), 0, cols - 1); }
  int Row(double y) const { return std::clamp(static_cast<int>(std::floor(y / cell)), 0, rows - 1); }
  int CellOf(double x, double y) const { return Row(y) * cols + Col(x); }
};

// A feature of a moved into b and projected; `ok` false when behind the camera or outside the image.
struct Projection {
  double u = 0, v = 0;
  bool ok = false;
};

std::vector<Projection> Predict(const FrameFeatures& a, const Eigen::Isometry3d& b_from_a, const Intrinsics& K,
                                int width, int height) {
  std::vector<Projection> out(a.size());
  for (size_t i = 0; i < a.size(); ++i) {
    if (!a.has_depth[i]) continue;
    const Eigen::Vector3d p = b_from_a * a.points[i].cast<double>();
    if (!(p.z() > 1e-6)) continue;
    const Eigen::Vector2d uv = K.Project(p);
    if (!(uv.x() >= 0 && uv.x() < width && uv.y() >= 0 && uv.y() < height)) continue;
    out[i] = {uv.x(), uv.y(), true};
  }
  return out;
}

// Cells of one grid row are adjacent in CSR order, so each row of the window is one run of items.
// The updates are written as selects: which candidate wins is data-dependent, and branching on it
// mispredicts often (measured on teddy: branching is a third slower).
__attribute__((always_inline)) inline void ScanWindows(const Rows& a, const std::vector<Projection>& proj,
                                                       const Rows& b, const Grid& grid, double radius,
                                                       Scan* scan) {
  const float r2 = static_cast<float>(radius * radius);
  int* col_best = scan->col_best.data();
  int* col_best_row = scan->col_best_row.data();
  for (int i = 0; i < static_cast<int>(proj.size()); ++i) {
    const Projection& p = proj[i];
    if (!p.ok) continue;
    const uint8_t* q = a[i];
    const float u = static_cast<float>(p.u), v = static_cast<float>(p.v);
    const int c0 = grid.Col(p.u - radius), c1 = grid.Col(p.u + radius);
    const int r0 = grid.Row(p.v - radius), r1 = grid.Row(p.v + radius);
    int best = INT_MAX, second = INT_MAX, best_j = -1;
    for (int r = r0; r <= r1; ++r) {
      const int end = grid.start[r * grid.cols + c1 + 1];
      for (int t = grid.start[r * grid.cols + c0]; t < end; ++t) {
        const float du = grid.xs[t] - u, dv = grid.ys[t] - v;
        const int j = grid.items[t];
        const int d = du * du + dv * dv <= r2 ? Hamming256(q, b[j]) : INT_MAX;  // INT_MAX never wins
        const bool wins = d < best || (d == best && j < best_j);
        second = wins ? best : std::min(second, d);
        best_j = wins ? j : best_j;
        best = wins ? d : best;
        // Rows come in increasing i, so strict < leaves ties with the lower row.
        const bool col_wins = d < col_best[j];
        col_best_row[j] = col_wins ? i : col_best_row[j];
        col_best[j] = col_wins ? d : col_best[j];
      }
    }
    scan->best[i] = best, scan->second[i] = second, scan->best_col[i] = best_j;
  }
}

void ScanWindowsGeneric(const Rows& a, const std::vector<Projection>& proj, const Rows& b, const Grid& grid,
                        double radius, Scan* scan) {
  ScanWindows(a, proj, b, grid, radius, scan);
}
__attribute__((target("popcnt"))) void ScanWindowsPopcnt(const Rows& a, const std::vector<Projection>& proj,
                                                         const Rows& b, const Grid& grid, double radius,
                                                         Scan* scan) {
  ScanWindows(a, proj, b, grid, radius, scan);
}

__attribute__((target("popcnt"))) int HammingPopcnt(const uint8_t* x, const uint8_t* y) { return Hamming256(x, y); }


}  // namespace

int HammingDistance(const uint8_t* x, const uint8_t* y) { return CpuHasPopcnt() ? HammingPopcnt(x, y) : Hamming256(x, y); }

std::vector<Match> MatchBruteForce(const FrameFeatures& a, const FrameFeatures& b, const MatchOptions& options) {
  options.Check();
  const Rows ra = RowsOf(a, "MatchBruteForce"), rb = RowsOf(b, "MatchBruteForce");
  if (a.size() == 0 || b.size() == 0) return {};
  Scan scan(a.size(), b.size());
  const int na = static_cast<int>(a.size()), nb = static_cast<int>(b.size());
  if (CpuHasPopcnt()) {
    ScanAllPopcnt(ra, na, rb, nb, &scan);
  } else {
    ScanAllGeneric(ra, na, rb, nb, &scan);
  }
  return scan.Accept(options);
}

std::vector<Match> MatchInWindow(const FrameFeatures& a, const FrameFeatures& b, const Eigen::Isometry3d& b_from_a,
                                 const Intrinsics& K, double radius, const MatchOptions& options) {
  options.Check();
  if (!(radius > 0)) throw std::invalid_argument("MatchInWindow: radius must be > 0 px");
  const Rows ra = RowsOf(a, "MatchInWindow"), rb = RowsOf(b, "MatchInWindow");
  if (a.points.size() != a.size() || a.has_depth.size() != a.size())
    throw std::invalid_argument("MatchInWindow: frame a needs one point and depth flag per keypoint");
  if (a.size() == 0 || b.size() == 0) return {};
  const int width = b.width > 0 ? b.width : K.width, height = b.height > 0 ? b.height : K.height;
  const std::vector<Projection> proj = Predict(a, b_from_a, K, width, height);
  const Grid grid(b.keypoints, width, height, std::max(1.0, radius));
  Scan scan(a.size(), b.size());
  if (CpuHasPopcnt()) {
    ScanWindowsPopcnt(ra, proj, rb, grid, radius, &scan);
  } else {
    ScanWindowsGeneric(ra, proj, rb, grid, radius, &scan);
  }
  return scan.Accept(options);
}

}  // namespace recon
