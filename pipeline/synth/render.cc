#include "pipeline/synth/render.h"
#include "pipeline/core/depth_noise.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>

#include "pipeline/synth/random.h"

namespace recon::synth {

void RenderFrame(const Scene& scene, const Intrinsics& k, const Eigen::Isometry3d& world_from_cam, cv::Mat* bgr,
                 cv::Mat* depth, cv::Mat* cos_incidence) {
  bgr->create(k.height, k.width, CV_8UC3);
  depth->create(k.height, k.width, CV_32FC1);
  if (cos_incidence != nullptr) cos_incidence->create(k.height, k.width, CV_32FC1);
  const Eigen::Matrix3d r = world_from_cam.linear();
  const Eigen::Vector3d origin = world_from_cam.translation();
  const double pixel_angle = 1.0 / std::sqrt(k.fx * k.fy);  // rad per pixel near the axis
  tbb::parallel_for(tbb::blocked_range<int>(0, k.height, 8), [&](const tbb::blocked_range<int>& rows) {
    SurfaceHit hit;
    for (int y = rows.begin(); y != rows.end(); ++y) {
      auto* colour_row = bgr->ptr<cv::Vec3b>(y);
      auto* depth_row = depth->ptr<float>(y);
      float* cos_row = cos_incidence != nullptr ? cos_incidence->ptr<float>(y) : nullptr;
      for (int x = 0; x < k.width; ++x) {
        const Eigen::Vector3d ray((x - k.cx) / k.fx, (y - k.cy) / k.fy, 1.0);
        const double norm = ray.norm();
        const Eigen::Vector3d dir = r * (ray / norm);
        if (!scene.Intersect(origin, dir, &hit)) {
          colour_row[x] = cv::Vec3b(0, 0, 0);
          depth_row[x] = 0.0f;
          if (cos_row != nullptr) cos_row[x] = 0.0f;
          continue;
        }
        const double cos_inc = std::abs(dir.dot(hit.normal));
        // The pixel's footprint on the surface, stretched by the incidence (geometric mean of the
        // two directions), chooses the texture's mip level.
        const double footprint = hit.t * pixel_angle / (norm * norm) / std::sqrt(std::max(cos_inc, 0.02));
        colour_row[x] = scene.Colour(hit, footprint);
        depth_row[x] = static_cast<float>(hit.t / norm);  // distance along the ray -> z
        if (cos_row != nullptr) cos_row[x] = static_cast<float>(cos_inc);
      }
    }
  });
}

cv::Mat ApplyDepthNoise(const cv::Mat& depth, const cv::Mat& cos_incidence, const SynthOptions& o, int frame_index) {
  cv::Mat out(depth.size(), CV_32FC1);
  const double min_cos = std::cos(kMaxIncidenceDeg * 3.141592653589793 / 180.0);
  tbb::parallel_for(0, depth.rows, [&](int y) {
    Rng rng(StreamSeed(o.seed, Stream::kDepthNoise, {static_cast<uint64_t>(frame_index), static_cast<uint64_t>(y)}));
    const float* z_row = depth.ptr<float>(y);
    const float* cos_row = cos_incidence.ptr<float>(y);
    float* out_row = out.ptr<float>(y);
    for (int x = 0; x < depth.cols; ++x) {
      const double z = std::isfinite(z_row[x]) ? z_row[x] : 0.0;
      // Both draws happen for every pixel, so that the stream stays aligned with the pixels.
      const double gauss = rng.Normal();
      const double outlier_draw = rng.Uniform();
      double d = z;
      if (o.depth_noise) {
        const bool hole = z < kMinDepthRange || z > kMaxDepthRange || cos_row[x] < min_cos;
        d = hole ? 0.0 : z + KinectDepthSigma(z) * gauss;
      }
      if (outlier_draw < o.salt_pepper) {
        if (rng.Uniform() < 0.5) {
          d = 0.0;
        } else {
          // Rejection sampling of a depth far from the truth; 32 tries always suffice in practice.
          d = rng.Uniform(kMinDepthRange, kMaxDepthRange);
          for (int tries = 0; tries < 32 && z > 0 && std::abs(d - z) < 0.3; ++tries)
            d = rng.Uniform(kMinDepthRange, kMaxDepthRange);
        }
      }
      const double units = std::round(std::max(d, 0.0) * kDepthScale);
      out_row[x] = static_cast<float>(std::min(units, 65535.0) / kDepthScale);
    }
  });
  return out;
}

void AddImageNoise(cv::Mat* bgr, double sigma, uint64_t seed, int frame_index, int camera) {
  if (sigma <= 0) return;
  tbb::parallel_for(0, bgr->rows, [&](int y) {
    Rng rng(StreamSeed(seed, Stream::kImageNoise,
                       {static_cast<uint64_t>(frame_index), static_cast<uint64_t>(camera), static_cast<uint64_t>(y)}));
    uint8_t* row = bgr->ptr<uint8_t>(y);
    for (int i = 0; i < bgr->cols * 3; ++i)
      row[i] = static_cast<uint8_t>(std::clamp(std::round(row[i] + sigma * rng.Normal()), 0.0, 255.0));
  });
}

cv::Mat DepthToTum16(const cv::Mat& depth) {
  cv::Mat out(depth.size(), CV_16UC1);
  for (int y = 0; y < depth.rows; ++y) {
    const float* in = depth.ptr<float>(y);
    auto* o = out.ptr<uint16_t>(y);
    for (int x = 0; x < depth.cols; ++x) {
      const double z = in[x];
      o[x] = (std::isfinite(z) && z > 0) ? static_cast<uint16_t>(std::min(std::round(z * kDepthScale), 65535.0)) : 0;
    }
  }
  return out;
}

}  // namespace recon::synth
