#include "pipeline/synth/imu_sim.h"

#include <cmath>

#include "pipeline/synth/random.h"

namespace recon::synth {
namespace {

Eigen::Vector3d SignedBias(uint64_t seed, uint64_t which, double magnitude) {
  Rng rng(StreamSeed(seed, Stream::kImu, {which}));
  return magnitude * Eigen::Vector3d(rng.Sign(), rng.Sign(), rng.Sign());
}

}  // namespace

Eigen::Vector3d GyroBias(const SynthOptions& o) { return SignedBias(o.seed, 1, o.gyro_bias); }
Eigen::Vector3d AccelBias(const SynthOptions& o) { return SignedBias(o.seed, 2, o.accel_bias); }

std::vector<ImuSample> SimulateImu(const Trajectory& trajectory, const SynthOptions& o) {
  // Enough samples that the last is at or after the last frame.
  const long last = static_cast<long>(std::ceil(trajectory.Duration() * o.imu_rate - 1e-9));
  const Eigen::Vector3d bg = GyroBias(o), ba = AccelBias(o);
  const double sg = o.gyro_noise * std::sqrt(o.imu_rate), sa = o.accel_noise * std::sqrt(o.imu_rate);
  Rng rng(StreamSeed(o.seed, Stream::kImu, {3}));
  const Eigen::Matrix3d imu_from_cam = o.CamFromImuRotation().transpose();
  std::vector<ImuSample> samples;
  samples.reserve(static_cast<size_t>(last + 1));
  for (long k = 0; k <= last; ++k) {
    ImuSample s;
    s.t = static_cast<double>(k) / o.imu_rate;
    // Stamped imu_time_offset after the moment measured, in the IMU's own (mounted) frame.
    const TrajectoryState st = trajectory.State(s.t - o.imu_time_offset);
    const Eigen::Matrix3d r = st.world_from_cam.linear();
    s.gyro = imu_from_cam * st.angular_velocity + bg;
    s.accel = imu_from_cam * r.transpose() * (st.acceleration - GravityWorld()) + ba;
    // Always draw, so that the noise of sample k does not depend on whether noise is enabled.
    // One draw per statement, z to x (see NormalVector), so that the noise is the same whatever the
    // compiler's order of evaluating arguments.
    const Eigen::Vector3d ng = rng.NormalVector();
    const Eigen::Vector3d na = rng.NormalVector();
    s.gyro += sg * ng;
    s.accel += sa * na;
    samples.push_back(s);
  }
  return samples;
}

}  // namespace recon::synth
