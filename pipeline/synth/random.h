// Deterministic random numbers for the generator. Every consumer (a surface's texture, a frame's
// depth row, the IMU) draws from its own SplitMix64 stream keyed by (seed, purpose, indices), so
// results never depend on the thread count or the order of work, and the distributions are our own
// code (std:: distributions differ between standard libraries).
#pragma once

#include <cmath>
#include <cstdint>
#include <initializer_list>

#include <Eigen/Core>

namespace recon::synth {

// What a random stream is for; part of its key so that two purposes never share numbers.
enum class Stream : uint64_t { kScene = 1, kTexture = 2, kTrajectory = 3, kDepthNoise = 4, kImu = 5, kImageNoise = 6 };

// SplitMix64 finaliser: a bijective, well-mixing 64-bit hash.
inline uint64_t Mix64(uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

// The seed of the stream for `purpose` and the given indices (frame, row, surface, ...).
inline uint64_t StreamSeed(uint64_t seed, Stream purpose, std::initializer_list<uint64_t> keys = {}) {
  uint64_t h = Mix64(seed ^ Mix64(static_cast<uint64_t>(purpose)));
  for (uint64_t k : keys) h = Mix64(h ^ Mix64(k + 0x632be59bd9b4e019ULL));
  return h;
}

// A SplitMix64 generator with uniform and normal draws.
class Rng {
 public:
  explicit Rng(uint64_t seed) : state_(seed) {}

  uint64_t Next() {
    state_ += 0x9e3779b97f4a7c15ULL;
    uint64_t z = state_;
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
  }
  // Uniform in [0, 1), 53 random bits.
  double Uniform() { return static_cast<double>(Next() >> 11) * 0x1.0p-53; }
  // Uniform in [lo, hi).
  double Uniform(double lo, double hi) { return lo + (hi - lo) * Uniform(); }
  // Uniform integer in [lo, hi] (inclusive); the tiny modulo bias is irrelevant here.
  int UniformInt(int lo, int hi) { return lo + static_cast<int>(Next() % static_cast<uint64_t>(hi - lo + 1)); }
  // +1 or -1 with equal probability.
  double Sign() { return (Next() >> 63) ? 1.0 : -1.0; }
  // Standard normal (Box-Muller; the second value of each pair is kept for the next call).
  double Normal() {
    if (has_spare_) {
      has_spare_ = false;
      return spare_;
    }
    const double u1 = 1.0 - Uniform();  // (0, 1]: log stays finite
    const double u2 = Uniform();
    const double r = std::sqrt(-2.0 * std::log(u1));
    const double a = 6.283185307179586 * u2;
    spare_ = r * std::sin(a);
    has_spare_ = true;
    return r * std::cos(a);
  }
  // Three standard normals as (x, y, z), drawn z first: the order in which g++ evaluated
  // Vector3d(Normal(), Normal(), Normal()), whose order C++ leaves unspecified (clang goes x first).
  Eigen::Vector3d NormalVector() {
    const double z = Normal(), y = Normal(), x = Normal();
    return {x, y, z};
  }

 private:
  uint64_t state_;
  bool has_spare_ = false;
  double spare_ = 0.0;
};

}  // namespace recon::synth
