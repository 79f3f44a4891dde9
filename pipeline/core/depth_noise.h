// The axial depth noise of a Kinect-class structured-light sensor.
#pragma once

namespace recon {

// Standard deviation (m) of a depth measurement at depth z (m): 0.0012 + 0.0019 (z - 0.4)^2
// (Nguyen, Izadi & Lovell, 3DIMPVT 2012). Used to scale thresholds and to weight residuals.
inline double KinectDepthSigma(double z) { return 0.0012 + 0.0019 * (z - 0.4) * (z - 0.4); }

// The depth noise model of a session's depth: the Kinect model above, or, for depth from a stereo
// pair (z = f b / d), the propagated disparity noise sigma_z = z^2 sigma_d / (f b). Set from the
// session by the pipeline; not an option of its own.
struct DepthNoise {
  double stereo_fb = 0;        // f b, px m, of the rectified pair; 0 = a Kinect-class sensor
  double disparity_sigma = 0;  // px

  double Sigma(double z) const { return stereo_fb > 0 ? z * z * disparity_sigma / stereo_fb : KinectDepthSigma(z); }
  bool IsStereo() const { return stereo_fb > 0; }
};

}  // namespace recon
