// IMU files: CSV "t,gx,gy,gz,ax,ay,az" and TUM accelerometer.txt "t ax ay az" (one reader, the column
// count decides), through ReadImuFile on a file.
#include "pipeline/core/error.h"
#include "stages/decode/imu_reader.h"
#include "tests/fuzz/fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace recon;
  const std::filesystem::path file = fuzz::ScratchDir() / "imu.csv";
  fuzz::WriteBytes(file, fuzz::AsText(data, size));
  fuzz::ExpectReturnOrError("imu", [&] {
    const ImuData imu = ReadImuFile(file, 0.25);
    fuzz::Require(!imu.samples.empty(), "imu", "no samples and no error");
    for (size_t i = 1; i < imu.samples.size(); ++i)
      fuzz::Require(imu.samples[i].t > imu.samples[i - 1].t, "imu", "samples are not strictly increasing in time");
    for (const ImuSample& s : imu.samples)
      fuzz::Require(s.accel.allFinite() && s.gyro.allFinite() && (imu.has_gyro || s.gyro.isZero()), "imu",
                    "a sample with non-finite values, or gyro values in an accelerometer-only file");
  });
  return 0;
}
