// Rendering of colour and exact depth by ray casting, and the Kinect-like depth noise model.
#pragma once

#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include "pipeline/core/camera.h"
#include "pipeline/core/depth_noise.h"
#include "pipeline/synth/scene.h"
#include "pipeline/synth/synth_options.h"

namespace recon::synth {

constexpr double kDepthScale = 5000;     // TUM 16-bit depth units per metre
constexpr double kMinDepthRange = 0.4;   // nearer is a hole (the sensor's minimum range), m
constexpr double kMaxDepthRange = 5.0;   // farther is a hole, m
constexpr double kMaxIncidenceDeg = 75;  // steeper incidence angles are holes, degrees

// Renders the view of an ideal pinhole camera (distortion in `camera` is ignored) at
// world_from_cam: colour CV_8UC3 (BGR) and depth CV_32FC1 in metres along the optical axis
// (exact, noise-free; 0 where nothing is hit). `cos_incidence` (optional, CV_32FC1) receives
// |cos| of the angle between each pixel's ray and the surface normal. Parallel over rows.
void RenderFrame(const Scene& scene, const Intrinsics& camera, const Eigen::Isometry3d& world_from_cam, cv::Mat* bgr,
                 cv::Mat* depth, cv::Mat* cos_incidence = nullptr);

// What the sensor reports for an exact depth image (CV_32FC1). When options.depth_noise: Gaussian
// noise of KinectDepthSigma(z) on z, holes (0) beyond kMinDepthRange..kMaxDepthRange and where the
// incidence angle exceeds kMaxIncidenceDeg. Then options.salt_pepper of the pixels become outliers:
// half 0, half a random depth in [0.4, 5] m at least 0.3 m from the truth. Finally quantised to
// 1/kDepthScale m. Each row's random stream is keyed by (seed, frame_index, row), so a frame's noise
// is reproducible on its own and independent of the thread count.
cv::Mat ApplyDepthNoise(const cv::Mat& depth, const cv::Mat& cos_incidence, const SynthOptions& options,
                        int frame_index);

// Gaussian noise of `sigma` grey levels on every channel of a CV_8UC3 image, rounded and clamped;
// each row's stream keyed by (seed, frame_index, camera, row).
void AddImageNoise(cv::Mat* bgr, double sigma, uint64_t seed, int frame_index, int camera);

// Metres (CV_32FC1; 0 or NaN invalid) to TUM 16-bit depth (CV_16UC1, kDepthScale per metre, 0 invalid).
cv::Mat DepthToTum16(const cv::Mat& depth);

}  // namespace recon::synth
