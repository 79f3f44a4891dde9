#  5000
imu:
  file: imu.csv‡‡‡‡‡‡‡‡‡
  time_offset: .inf