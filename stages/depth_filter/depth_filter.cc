// The filter in one pass per pixel. A window median is needed only where a pixel actually changes:
// whether d deviates from the median m = w_r (the lower median of the n sorted valid window values
// w_0..w_{n-1}, r = (n-1)/2) follows from two counts, because a monotone predicate holds on a prefix
// (or suffix) of the sorted values:
//   m (1 + t) < d  <=>  #{w : w (1 + t) < d} >= r + 1
//   m (1 - t) > d  <=>  #{w : w (1 - t) > d} >= n - r
// These counts and the valid count n are branch-free and run in SIMD over blocks of pixels; the
// median itself (nth_element on the window) and the surface support are computed only for the few
// pixels that deviate. Invalid pixels are NaN in the padded working rows, so every comparison with
// them is false and they are never counted. Median mode needs every median: it sorts the windows of
// a block of pixels together with a sorting network (also vectorised), which beats a per-pixel
// nth_element several times over.
#include "stages/depth_filter/depth_filter.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <limits>
#include <stdexcept>
#include <vector>

namespace recon {

void DepthFilterOptions::Describe(OptionVisitor& v) {
  v.Field("enabled", &enabled, Any().Doc("false: pass the decoded depth through untouched"));
  v.Field("kernel", &kernel, Range(3, 15).Doc("side of the square median window, px, odd"));
  v.Field("peak_threshold", &peak_threshold,
          Range(1e-3, 1).Doc("deviation from the window median that makes a peak, fraction of the median"));
  v.Field("peak_action", &peak_action,
          OneOf({"replace", "invalidate"}).Doc("what a peak becomes: its neighbours' median, or invalid (0)"));
  v.Field("mode", &mode, OneOf({"peaks", "median"}).Doc("peaks: only peaks change; median: classic smoothing"));
  v.Field("surface_support", &surface_support,
          Range(0, 224).Doc("neighbours agreeing with a candidate that make it a surface, not a peak; 0: off"));
  v.Field("min_depth", &min_depth, Range(0, 1000).Doc("valid depth range, lower end, m"));
  v.Field("max_depth", &max_depth, Range(0, 1000).Doc("valid depth range, upper end, m"));
  v.Field("min_valid_fraction", &min_valid_fraction,
          Range(0, 1).Doc("valid fraction of the window needed to judge a pixel (centre included)"));
  v.Field("fill_holes", &fill_holes, Any().Doc("fill isolated invalid pixels with their neighbours' median"));
  v.Field("fill_min_valid", &fill_min_valid,
          Range(0.5, 1).Doc("fraction of the window valid and agreeing with the median needed to fill"));
}

void DepthFilterOptions::Check() const {
  CheckSpecs(*this);
  if (kernel % 2 == 0) throw OptionError("kernel", "must be odd (px)");
  if (surface_support < 0 || surface_support >= kernel * kernel)
    throw OptionError("surface_support", "must be in 0..kernel*kernel-1");
  if (!(min_depth < max_depth)) throw OptionError("max_depth", "must be greater than min_depth (m)");
}

namespace {

constexpr int kBlock = 16;      // pixels per vectorised block (a multiple of any SIMD width)
constexpr int kSliceRows = 16;  // output rows per padded working slice (small enough to stay in cache)
constexpr float kInvalid = std::numeric_limits<float>::quiet_NaN();
constexpr float kInf = std::numeric_limits<float>::infinity();
using Lanes = std::array<float, kBlock>;  // one value for each pixel of a block

// Smallest count of window pixels that is at least `fraction` of the window.
int CountFor(double fraction, int window) {
  return std::max(1, static_cast<int>(std::ceil(fraction * window - 1e-9)));
}

// Batcher's odd-even merge sort network for the next power of two >= n (Knuth, TAOCP 3, 5.3.4),
// keeping only comparators within the first n slots: the others would compare with +inf padding.
std::vector<std::pair<int, int>> SortingNetwork(int n) {
  int size = 1;
  while (size < n) size <<= 1;
  std::vector<std::pair<int, int>> net;
  for (int p = 1; p < size; p <<= 1)
    for (int k = p; k >= 1; k >>= 1)
      for (int j = k % p; j + k < size; j += 2 * k)
        for (int i = 0; i < std::min(k, size - j - k); ++i)
          if ((i + j) / (2 * p) == (i + j + k) / (2 * p) && i + j + k < n) net.emplace_back(i + j, i + j + k);
  return net;
}

// Settings derived once per call.
struct Params {
  int k = 5, r = 2, window = 25;
  float up = 1.05f, down = 0.95f, rel = 0.05f;  // 1 + t, 1 - t, t
  float min_depth = 0.1f, max_depth = 10.0f;
  int need_valid = 8, need_fill = 19, surface_support = 3;
  bool replace = true, median_mode = false, fill = false;
  std::vector<std::pair<int, int>> network;  // median mode only
};

// A padded copy of some rows of the input: invalid and out-of-range pixels are NaN, with a NaN
// border of r pixels (and kBlock spare columns for the last block). Row 0 is input row y0 - r.
struct Slice {
  cv::Mat pad;
  int y0 = 0;
};

// Per-task buffers, reused from row to row.
struct Workspace {
  Slice slice;
  std::vector<float> window;  // k*k values for nth_element
  std::vector<Lanes> sorted;  // k*k slots of a block, median mode

  explicit Workspace(const Params& p)
      : window(static_cast<size_t>(p.window)), sorted(p.median_mode ? static_cast<size_t>(p.window) : 0) {}
};

void FillSlice(const cv::Mat& depth, int y0, int y1, const Params& p, Slice* s, DepthFilterStats* stats) {
  s->y0 = y0;
  s->pad.create(y1 - y0 + 2 * p.r, depth.cols + 2 * p.r + kBlock, CV_32FC1);
  for (int py = 0; py < s->pad.rows; ++py) {
    float* w = s->pad.ptr<float>(py);
    std::fill(w, w + s->pad.cols, kInvalid);
    const int y = y0 - p.r + py;
    if (y < 0 || y >= depth.rows) continue;
    const bool own = y >= y0 && y < y1;  // count each row once, in the slice that outputs it
    const float* in = depth.ptr<float>(y);
    for (int x = 0; x < depth.cols; ++x) {
      const float d = in[x];
      if (!(d > 0.0f)) continue;  // 0, negative, NaN
      if (d < p.min_depth || d > p.max_depth) {
        stats->out_of_range += own;
        continue;
      }
      w[x + p.r] = d;
      stats->valid_in += own;
    }
  }
}

// Four floats / ints in one SIMD register: GCC and Clang vector extensions, which compile to SSE2 on
// baseline x86-64 (no ISA flags) and to NEON on ARM. Accumulating a pixel's 25 window comparisons
// in registers is 1.5x faster than what the auto-vectoriser makes of the same loop.
typedef float F4 __attribute__((vector_size(16)));
typedef int I4 __attribute__((vector_size(16)));

F4 LoadF4(const float* p) {
  F4 v;
  std::memcpy(&v, p, sizeof(v));  // an unaligned load
  return v;
}

// The counts of one block of pixels (see the top of the file).
struct BlockCounts {
  int valid[kBlock];  // n
  int below[kBlock];  // #{w (1 + t) < d}
  int above[kBlock];  // #{w (1 - t) > d}
};

// `rows` points at the k padded rows of the window, `x0` is the block's first output column.
void CountBlock(const float* const* rows, int x0, const Params& p, BlockCounts* c) {
  const F4 up = {p.up, p.up, p.up, p.up}, down = {p.down, p.down, p.down, p.down};
  for (int i = 0; i < kBlock; i += 4) {
    const F4 d = LoadF4(rows[p.r] + x0 + i + p.r);
    I4 valid = {0, 0, 0, 0}, below = valid, above = valid;
    for (int dy = 0; dy < p.k; ++dy) {
      const float* row = rows[dy] + x0 + i;
      for (int dx = 0; dx < p.k; ++dx) {
        const F4 w = LoadF4(row + dx);
        valid -= w == w;  // a true comparison is -1
        below -= w * up < d;
        above -= w * down > d;
      }
    }
    std::memcpy(c->valid + i, &valid, sizeof(valid));
    std::memcpy(c->below + i, &below, sizeof(below));
    std::memcpy(c->above + i, &above, sizeof(above));
  }
}

// One comparator of the network for all the pixels of a block. The slots never overlap (a != b);
// __restrict tells the vectoriser so.
void CompareExchange(float* __restrict a, float* __restrict b) {
  for (int i = 0; i < kBlock; ++i) {
    const float lo = std::min(a[i], b[i]);
    b[i] = std::max(a[i], b[i]);
    a[i] = lo;
  }
}

void SortBlock(const float* const* rows, int x0, const Params& p, Lanes* sorted) {
  int slot = 0;
  for (int dy = 0; dy < p.k; ++dy)
    for (int dx = 0; dx < p.k; ++dx, ++slot) {
      const float* w = rows[dy] + x0 + dx;
      Lanes v;  // through a local array, which the vectoriser handles
      for (int i = 0; i < kBlock; ++i) v[i] = w[i] == w[i] ? w[i] : kInf;
      sorted[slot] = v;
    }
  for (const auto& [a, b] : p.network) CompareExchange(sorted[a].data(), sorted[b].data());
}

// Lower median of the valid window values around column x (the centre left out when `skip_centre`);
// NaN when none is valid. `buf` holds k*k floats.
float WindowMedian(const float* const* rows, int x, const Params& p, bool skip_centre, float* buf) {
  int n = 0;
  for (int dy = 0; dy < p.k; ++dy)
    for (int dx = 0; dx < p.k; ++dx) {
      const float w = rows[dy][x + dx];
      if (w == w && !(skip_centre && dy == p.r && dx == p.r)) buf[n++] = w;
    }
  if (n == 0) return kInvalid;
  float* mid = buf + (n - 1) / 2;
  std::nth_element(buf, mid, buf + n);
  return *mid;
}

// Number of valid window values around column x within rel * value of `value`.
int Agreeing(const float* const* rows, int x, const Params& p, float value) {
  int n = 0;
  const float tol = p.rel * value;
  for (int dy = 0; dy < p.k; ++dy)
    for (int dx = 0; dx < p.k; ++dx) n += std::abs(rows[dy][x + dx] - value) <= tol;
  return n;
}

// Output value of one pixel given its counts; `sorted_median` is the window median in median mode.
float FilterPixel(const float* const* rows, int x, float d, int n, int below, int above, float sorted_median,
                  const Params& p, DepthFilterStats* s, float* buf) {
  if (!(d == d)) {
    if (!p.fill || n < p.need_fill) return 0.0f;
    const float m = WindowMedian(rows, x, p, /*skip_centre=*/false, buf);
    if (Agreeing(rows, x, p, m) < p.need_fill) return 0.0f;
    ++s->holes_filled;
    return m;
  }
  if (n < p.need_valid) return d;  // too few neighbours to judge
  const int r = (n - 1) / 2;
  const bool deviates = below >= r + 1 || above >= n - r;
  // The support includes the centre itself, hence the - 1.
  if (deviates && !(p.surface_support > 0 && Agreeing(rows, x, p, d) - 1 >= p.surface_support)) {
    if (!p.replace) {
      ++s->peaks_invalidated;
      return 0.0f;
    }
    ++s->peaks_replaced;
    return WindowMedian(rows, x, p, /*skip_centre=*/true, buf);  // n >= 2 here, so never NaN
  }
  return p.median_mode ? sorted_median : d;
}

// Filters output row y of the workspace's slice.
void FilterRow(int y, const Params& p, float* out, DepthFilterStats* s, Workspace* ws) {
  const cv::Mat& pad = ws->slice.pad;
  const int width = pad.cols - 2 * p.r - kBlock;
  const float* rows[16];
  for (int dy = 0; dy < p.k; ++dy) rows[dy] = pad.ptr<float>(y - ws->slice.y0 + dy);
  BlockCounts c;
  for (int x0 = 0; x0 < width; x0 += kBlock) {
    CountBlock(rows, x0, p, &c);
    if (p.median_mode) SortBlock(rows, x0, p, ws->sorted.data());
    for (int i = 0; i < kBlock && x0 + i < width; ++i) {
      const int x = x0 + i, n = c.valid[i];
      const float median = p.median_mode && n > 0 ? ws->sorted[static_cast<size_t>((n - 1) / 2)][i] : 0.0f;
      const float v =
          FilterPixel(rows, x, rows[p.r][x + p.r], n, c.below[i], c.above[i], median, p, s, ws->window.data());
      out[x] = v;
      s->valid_out += v > 0.0f;
    }
  }
}

Params MakeParams(const DepthFilterOptions& o) {
  Params p;
  p.k = o.kernel;
  p.r = o.kernel / 2;
  p.window = o.kernel * o.kernel;
  p.rel = static_cast<float>(o.peak_threshold);
  p.up = 1.0f + p.rel;
  p.down = 1.0f - p.rel;
  p.min_depth = static_cast<float>(o.min_depth);
  p.max_depth = static_cast<float>(o.max_depth);
  p.need_valid = CountFor(o.min_valid_fraction, p.window);
  p.need_fill = CountFor(o.fill_min_valid, p.window);
  p.surface_support = o.surface_support;
  p.replace = o.peak_action == "replace";
  p.median_mode = o.mode == "median";
  p.fill = o.fill_holes;
  if (p.median_mode) p.network = SortingNetwork(p.window);
  return p;
}

void Add(const DepthFilterStats& b, DepthFilterStats* a) {
  a->valid_in += b.valid_in;
  a->valid_out += b.valid_out;
  a->peaks_replaced += b.peaks_replaced;
  a->peaks_invalidated += b.peaks_invalidated;
  a->holes_filled += b.holes_filled;
  a->out_of_range += b.out_of_range;
}

// The filter switched off: invalid values become 0, nothing else changes.
cv::Mat PassThrough(const cv::Mat& depth, DepthFilterStats* stats) {
  cv::Mat out(depth.rows, depth.cols, CV_32FC1);
  for (int y = 0; y < depth.rows; ++y) {
    const float* in = depth.ptr<float>(y);
    float* o = out.ptr<float>(y);
    for (int x = 0; x < depth.cols; ++x) {
      o[x] = in[x] > 0.0f ? in[x] : 0.0f;
      stats->valid_in += in[x] > 0.0f;
    }
  }
  stats->valid_out = stats->valid_in;
  return out;
}

}  // namespace

cv::Mat FilterDepth(const cv::Mat& depth_m, const DepthFilterOptions& options, DepthFilterStats* stats) {
  if (depth_m.type() != CV_32FC1 && !depth_m.empty())
    throw std::invalid_argument("FilterDepth: depth must be CV_32FC1 (metres), got OpenCV type " +
                                std::to_string(depth_m.type()));
  options.Check();
  DepthFilterStats total;
  cv::Mat out;
  if (depth_m.empty()) {
    out.create(0, 0, CV_32FC1);
  } else if (!options.enabled) {
    out = PassThrough(depth_m, &total);
  } else {
    out.create(depth_m.rows, depth_m.cols, CV_32FC1);
    const Params p = MakeParams(options);
    // Slices of rows are independent and integer counts add up the same in any order, so the
    // result does not depend on the number of threads or on how TBB splits the rows.
    total = tbb::parallel_reduce(
        tbb::blocked_range<int>(0, depth_m.rows, kSliceRows), DepthFilterStats(),
        [&](const tbb::blocked_range<int>& range, DepthFilterStats acc) {
          Workspace ws(p);
          for (int y0 = range.begin(); y0 < range.end(); y0 += kSliceRows) {
            const int y1 = std::min(range.end(), y0 + kSliceRows);
            FillSlice(depth_m, y0, y1, p, &ws.slice, &acc);
            for (int y = y0; y < y1; ++y) FilterRow(y, p, out.ptr<float>(y), &acc, &ws);
          }
          return acc;
        },
        [](DepthFilterStats a, const DepthFilterStats& b) {
          Add(b, &a);
          return a;
        });
  }
  if (stats) *stats = total;
  return out;
}

}  // namespace recon
