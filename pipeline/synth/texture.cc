#include "pipeline/synth/texture.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <string>

#include "pipeline/synth/random.h"

namespace recon::synth {
namespace {

constexpr int kMipLevels = 5;  // up to 16 texels per level-0 texel: enough for 5 m at grazing angles

// One octave of value noise: random values on a square lattice of `spacing` texels, interpolated
// with a smoothstep (C1, no lattice-aligned creases).
struct NoiseOctave {
  int spacing = 1;
  int cols = 0;
  double amplitude = 0;
  std::vector<float> lattice;

  float At(int x, int y) const {
    const int gx = x / spacing, gy = y / spacing;
    const float fx = static_cast<float>(x % spacing) / static_cast<float>(spacing);
    const float fy = static_cast<float>(y % spacing) / static_cast<float>(spacing);
    const float sx = fx * fx * (3 - 2 * fx), sy = fy * fy * (3 - 2 * fy);
    const float* r0 = &lattice[static_cast<size_t>(gy) * static_cast<size_t>(cols)];
    const float* r1 = r0 + cols;
    const float top = r0[gx] + (r0[gx + 1] - r0[gx]) * sx;
    const float bottom = r1[gx] + (r1[gx + 1] - r1[gx]) * sx;
    return static_cast<float>(amplitude) * (top + (bottom - top) * sy);
  }
};

cv::Vec3f RandomColour(Rng& rng) {
  return {static_cast<float>(rng.Uniform(0, 255)), static_cast<float>(rng.Uniform(0, 255)),
          static_cast<float>(rng.Uniform(0, 255))};
}

// A shape colour, mostly dark on a bright background and bright on a dark one, so that most
// shapes have strong corners against what surrounds them.
cv::Scalar RandomScalar(Rng& rng, double background) {
  const double p_dark = background > 128 ? 0.75 : 0.25;
  const double base = rng.Uniform() < p_dark ? rng.Uniform(0, 70) : rng.Uniform(170, 255);
  return {std::clamp(base + rng.Uniform(-60, 60), 0.0, 255.0), std::clamp(base + rng.Uniform(-60, 60), 0.0, 255.0),
          std::clamp(base + rng.Uniform(-60, 60), 0.0, 255.0)};
}

// Background: two colours mixed by four octaves of noise (features of 1.5 cm to 40 cm). Returns
// the background's mean brightness.
double FillNoise(cv::Mat* image, double texel_m, Rng& rng) {
  const double spacings_m[] = {0.40, 0.13, 0.045, 0.015};
  const double amplitudes[] = {0.45, 0.3, 0.18, 0.1};
  std::vector<NoiseOctave> octaves;
  for (int k = 0; k < 4; ++k) {
    NoiseOctave o;
    o.spacing = std::max(2, static_cast<int>(std::lround(spacings_m[k] / texel_m)));
    o.amplitude = amplitudes[k];
    o.cols = image->cols / o.spacing + 2;
    const int rows = image->rows / o.spacing + 2;
    o.lattice.resize(static_cast<size_t>(o.cols) * static_cast<size_t>(rows));
    for (float& value : o.lattice) value = static_cast<float>(rng.Uniform(-1, 1));
    octaves.push_back(std::move(o));
  }
  const cv::Vec3f c1 = RandomColour(rng), c2 = RandomColour(rng);
  tbb::parallel_for(0, image->rows, [&](int y) {
    auto* row = image->ptr<cv::Vec3b>(y);
    for (int x = 0; x < image->cols; ++x) {
      float n = 0;
      for (const NoiseOctave& o : octaves) n += o.At(x, y);
      const float w = std::clamp(0.5f + 0.8f * n, 0.0f, 1.0f);
      const cv::Vec3f c = c1 * (1 - w) + c2 * w;
      row[x] =
          cv::Vec3b(cv::saturate_cast<uchar>(c[0]), cv::saturate_cast<uchar>(c[1]), cv::saturate_cast<uchar>(c[2]));
    }
  });
  return (c1[0] + c1[1] + c1[2] + c2[0] + c2[1] + c2[2]) / 6.0;
}

// Shapes of 1 to 15 cm, a few dozen per square metre: corners and blobs at every scale ORB uses.
void DrawShapes(cv::Mat* image, double texel_m, double background, Rng& rng) {
  const double area_m2 = image->rows * image->cols * texel_m * texel_m;
  const int count = std::max(6, static_cast<int>(area_m2 * 90));
  const auto px = [&](double metres) { return std::max(1, static_cast<int>(std::lround(metres / texel_m))); };
  const char kGlyphs[] = "ABCDEFGHJKLMNPQRSTUVWXYZ0123456789#%&@+=?";
  const int kFonts[] = {cv::FONT_HERSHEY_SIMPLEX, cv::FONT_HERSHEY_DUPLEX, cv::FONT_HERSHEY_COMPLEX,
                        cv::FONT_HERSHEY_TRIPLEX, cv::FONT_HERSHEY_PLAIN};
  for (int i = 0; i < count; ++i) {
    // Two statements: the order of evaluating arguments is the compiler's (g++: last first).
    const int centre_y = rng.UniformInt(0, image->rows - 1), centre_x = rng.UniformInt(0, image->cols - 1);
    const cv::Point centre(centre_x, centre_y);
    const cv::Scalar colour = RandomScalar(rng, background);
    const double kind = rng.Uniform();
    if (kind < 0.3) {
      const int w = px(rng.Uniform(0.01, 0.15)), h = px(rng.Uniform(0.01, 0.15));
      const int thickness = rng.Uniform() < 0.6 ? cv::FILLED : px(rng.Uniform(0.003, 0.012));
      cv::rectangle(*image, cv::Rect(centre.x - w / 2, centre.y - h / 2, w, h), colour, thickness, cv::LINE_AA);
    } else if (kind < 0.5) {
      const int thickness = rng.Uniform() < 0.6 ? cv::FILLED : px(rng.Uniform(0.003, 0.01));
      cv::circle(*image, centre, px(rng.Uniform(0.006, 0.07)), colour, thickness, cv::LINE_AA);
    } else if (kind < 0.65) {
      const double angle = rng.Uniform(0, 6.283185307179586), length = rng.Uniform(0.04, 0.3) / texel_m;
      const cv::Point end(centre.x + static_cast<int>(length * std::cos(angle)),
                          centre.y + static_cast<int>(length * std::sin(angle)));
      cv::line(*image, centre, end, colour, px(rng.Uniform(0.003, 0.012)), cv::LINE_AA);
    } else {
      std::string text;
      const int length = rng.UniformInt(1, 6);
      for (int k = 0; k < length; ++k) text += kGlyphs[rng.UniformInt(0, static_cast<int>(sizeof(kGlyphs)) - 2)];
      const int font = kFonts[rng.UniformInt(0, 4)];
      // Hershey glyphs are ~22 units tall at scale 1: pick a scale for 1.5 to 8 cm glyphs.
      const double scale = rng.Uniform(0.015, 0.08) / texel_m / 22.0;
      const int thickness = std::max(1, static_cast<int>(scale * rng.Uniform(1.5, 4.0)));
      cv::putText(*image, text, centre, font, scale, colour, thickness, cv::LINE_AA);
    }
  }
}

// Next mip level: exact 2x2 box average (integer arithmetic, rounded), the last odd row/column dropped.
cv::Mat HalfSize(const cv::Mat& src) {
  cv::Mat dst(std::max(1, src.rows / 2), std::max(1, src.cols / 2), CV_8UC3);
  for (int y = 0; y < dst.rows; ++y) {
    const auto* r0 = src.ptr<cv::Vec3b>(std::min(2 * y, src.rows - 1));
    const auto* r1 = src.ptr<cv::Vec3b>(std::min(2 * y + 1, src.rows - 1));
    auto* out = dst.ptr<cv::Vec3b>(y);
    for (int x = 0; x < dst.cols; ++x) {
      const int x0 = std::min(2 * x, src.cols - 1), x1 = std::min(2 * x + 1, src.cols - 1);
      for (int c = 0; c < 3; ++c)
        out[x][c] = static_cast<uchar>((r0[x0][c] + r0[x1][c] + r1[x0][c] + r1[x1][c] + 2) / 4);
    }
  }
  return dst;
}

}  // namespace

Texture Texture::Make(double width_m, double height_m, double texel_m, double shade, uint64_t seed) {
  Rng rng(seed);
  Texture t;
  t.texel_ = texel_m;
  const int cols = std::max(2, static_cast<int>(std::ceil(width_m / texel_m)));
  const int rows = std::max(2, static_cast<int>(std::ceil(height_m / texel_m)));
  cv::Mat base(rows, cols, CV_8UC3);
  const double background = FillNoise(&base, texel_m, rng);
  DrawShapes(&base, texel_m, background, rng);
  base.convertTo(base, CV_8UC3, shade);
  t.levels_.push_back(base);
  for (int k = 1; k < kMipLevels && t.levels_.back().rows > 2 && t.levels_.back().cols > 2; ++k)
    t.levels_.push_back(HalfSize(t.levels_.back()));
  return t;
}

cv::Vec3f Texture::SampleLevel(int level, double u, double v) const {
  const cv::Mat& image = levels_[static_cast<size_t>(level)];
  const double scale = 1.0 / (texel_ * static_cast<double>(1 << level));
  // Texel (i, j) covers [i, i+1) x [j, j+1) in texel units: its centre is at i + 0.5.
  const double x = std::clamp(u * scale - 0.5, 0.0, image.cols - 1.0);
  const double y = std::clamp(v * scale - 0.5, 0.0, image.rows - 1.0);
  const int x0 = static_cast<int>(x), y0 = static_cast<int>(y);
  const int x1 = std::min(x0 + 1, image.cols - 1), y1 = std::min(y0 + 1, image.rows - 1);
  const float ax = static_cast<float>(x - x0), ay = static_cast<float>(y - y0);
  const auto* r0 = image.ptr<cv::Vec3b>(y0);
  const auto* r1 = image.ptr<cv::Vec3b>(y1);
  const cv::Vec3f top = cv::Vec3f(r0[x0]) * (1 - ax) + cv::Vec3f(r0[x1]) * ax;
  const cv::Vec3f bottom = cv::Vec3f(r1[x0]) * (1 - ax) + cv::Vec3f(r1[x1]) * ax;
  return top * (1 - ay) + bottom * ay;
}

cv::Vec3f Texture::Sample(double u, double v, double footprint_m) const {
  // Trilinear mip filtering: level log2(footprint / texel), blended between its two neighbours.
  const double lod = std::clamp(std::log2(std::max(footprint_m, 1e-9) / texel_), 0.0, levels() - 1.0);
  const int l0 = static_cast<int>(lod);
  const float a = static_cast<float>(lod - l0);
  if (a == 0.0f || l0 + 1 >= levels()) return SampleLevel(l0, u, v);
  return SampleLevel(l0, u, v) * (1 - a) + SampleLevel(l0 + 1, u, v) * a;
}

}  // namespace recon::synth
