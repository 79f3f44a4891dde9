// Butterworth biquad by the bilinear transform with pre-warping (Oppenheim & Schafer, "Discrete-Time
// Signal Processing", 3rd ed., sec. 7.2): K = tan(pi fc / fs),
//   b = (K^2, 2K^2, K^2) / d,  a = (1, 2(K^2 - 1), 1 - sqrt2 K + K^2) / d,  d = 1 + sqrt2 K + K^2,
// run in transposed direct form II. Forward then backward (Gustafsson, "Determining the initial
// states in forward-backward filtering", IEEE TSP 1996) gives the zero-phase response |H(f)|^2.
#include "stages/imu/imu_filter.h"

#include <algorithm>
#include <cmath>

namespace recon {

void ImuFilterOptions::Describe(OptionVisitor& v) {
  v.Field("cutoff_hz", &cutoff_hz, AtLeast(0).Doc("Hz, -6 dB cutoff of the zero-phase low-pass; 0 = off"));
  v.Field("time_offset", &time_offset, Range(-10, 10).Doc("s, added to IMU timestamps (IMU -> camera clock)"));
}

void ImuFilterOptions::Check() const {
  CheckSpecs(*this);
}

namespace {

constexpr double kPi = 3.14159265358979323846;

struct Biquad {
  double b0, b1, b2, a1, a2;
};

Biquad Butterworth2(double cutoff_hz, double rate_hz) {
  const double k = std::tan(kPi * cutoff_hz / rate_hz), s2 = std::sqrt(2.0);
  const double d = 1 + s2 * k + k * k;
  return {k * k / d, 2 * k * k / d, k * k / d, 2 * (k * k - 1) / d, (1 - s2 * k + k * k) / d};
}

// One causal pass in transposed direct form II, the state started at the steady state of x[0]
// (the filter has unit DC gain, so a constant input passes through without a transient).
void Pass(const Biquad& f, std::vector<double>& x) {
  double z2 = (f.b2 - f.a2) * x[0];
  double z1 = (f.b1 - f.a1) * x[0] + z2;
  for (double& v : x) {
    const double in = v, out = f.b0 * in + z1;
    z1 = f.b1 * in - f.a1 * out + z2;
    z2 = f.b2 * in - f.a2 * out;
    v = out;
  }
}

// filtfilt of one channel with odd reflection of `pad` samples at each end.
void FiltFilt(const Biquad& f, int pad, std::vector<double>& x) {
  const int n = static_cast<int>(x.size());
  std::vector<double> ext;
  ext.reserve(static_cast<size_t>(n + 2 * pad));
  for (int k = pad; k >= 1; --k) ext.push_back(2 * x[0] - x[static_cast<size_t>(k)]);
  ext.insert(ext.end(), x.begin(), x.end());
  for (int k = 1; k <= pad; ++k) ext.push_back(2 * x[static_cast<size_t>(n - 1)] - x[static_cast<size_t>(n - 1 - k)]);
  Pass(f, ext);
  std::reverse(ext.begin(), ext.end());
  Pass(f, ext);
  std::reverse(ext.begin(), ext.end());
  std::copy(ext.begin() + pad, ext.begin() + pad + n, x.begin());
}

double MedianSpacing(const std::vector<ImuSample>& s) {
  std::vector<double> dt;
  for (size_t k = 1; k < s.size(); ++k)
    if (s[k].t > s[k - 1].t) dt.push_back(s[k].t - s[k - 1].t);
  if (dt.empty()) return 0;
  std::nth_element(dt.begin(), dt.begin() + static_cast<long>(dt.size() / 2), dt.end());
  return dt[dt.size() / 2];
}

// Filters samples [begin, end) in place, all six channels.
void FilterRun(std::vector<ImuSample>& s, size_t begin, size_t end, double cutoff_hz, double spacing) {
  const size_t n = end - begin;
  const double rate = 1.0 / spacing;
  if (n < 3 || cutoff_hz >= 0.5 * rate) return;
  const Biquad f = Butterworth2(cutoff_hz, rate);
  // About three time constants of the filter (fs / (2 pi fc) samples each), at least scipy's 9.
  const int pad = static_cast<int>(std::min<double>(static_cast<double>(n - 1),
                                                    std::max(9.0, std::ceil(3 * rate / (2 * kPi * cutoff_hz)))));
  std::vector<double> x(n);
  for (int c = 0; c < 6; ++c) {
    const auto channel = [&](ImuSample& v) -> double& { return c < 3 ? v.gyro[c] : v.accel[c - 3]; };
    for (size_t k = 0; k < n; ++k) x[k] = channel(s[begin + k]);
    FiltFilt(f, pad, x);
    for (size_t k = 0; k < n; ++k) channel(s[begin + k]) = x[k];
  }
}

}  // namespace

std::vector<ImuSample> FilterImu(const std::vector<ImuSample>& samples, const ImuFilterOptions& options) {
  options.Check();
  std::vector<ImuSample> out = samples;
  for (ImuSample& s : out) s.t += options.time_offset;
  if (options.cutoff_hz == 0 || out.size() < 3) return out;
  const double spacing = MedianSpacing(out);
  if (!(spacing > 0)) return out;
  size_t begin = 0;
  for (size_t k = 1; k <= out.size(); ++k) {
    const bool split = k == out.size() || !(out[k].t > out[k - 1].t) || out[k].t - out[k - 1].t > 5 * spacing;
    if (!split) continue;
    FilterRun(out, begin, k, options.cutoff_hz, spacing);
    begin = k;
  }
  return out;
}

}  // namespace recon
