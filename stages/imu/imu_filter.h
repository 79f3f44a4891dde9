// Zero-phase low-pass filtering of IMU samples (vibration and sensor noise above the motion's band). Offline, so the
// filter may look ahead: a 2nd-order Butterworth run forward and then backward over the samples
// (filtfilt), whose combined response |H|^2 has no phase lag at all and -6 dB at the cutoff.
#pragma once

#include <vector>

#include "pipeline/config/options.h"
#include "stages/decode/session.h"

namespace recon {

// Options of the IMU filter (YAML section `imu`, with the noise model and ImuOptions).
struct ImuFilterOptions {
  double cutoff_hz = 20;    // Hz, -6 dB frequency of the forward-backward Butterworth; 0 = no filtering
  double time_offset = 0;   // s, added to every IMU timestamp (IMU clock -> camera clock)

  void Describe(OptionVisitor& v);
  // Throws OptionError(field, message): cutoff_hz >= 0, |time_offset| <= 10 s.
  void Check() const;
};

// Filters every axis of gyro and accel independently; timestamps are shifted by time_offset and
// nothing is resampled (the output has the input's samples, one for one). The sample rate is the
// median spacing of the stamps; a gap longer than 5 spacings (or a non-increasing stamp) splits the
// signal into runs that are filtered separately, so a dropout does not smear across it. A cutoff at
// or above the Nyquist frequency of a run leaves that run unfiltered. Ends are handled as in
// scipy's filtfilt: odd reflection of ~3 filter time constants and steady-state initial state.
std::vector<ImuSample> FilterImu(const std::vector<ImuSample>& samples, const ImuFilterOptions& options);

}  // namespace recon
