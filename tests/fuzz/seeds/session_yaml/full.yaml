name: lab_walk
notes: handheld, slow
format: tum
camera: {width: 640, height: 480, fx: 525.0, fy: 525.0, cx: 319.5, cy: 239.5, dist: [0.1, -0.2, 0.0, 0.0, 0.01]}
depth_scale: 5000
imu:
  file: imu.csv
  time_offset: -0.0125
  cam_from_imu: [1, 0, 0, 0.05,  0, 1, 0, 0,  0, 0, 1, 0.01,  0, 0, 0, 1]
  gravity: [0, 0, -9.81]
  gyro_noise: 1.7e-4
  accel_noise: 2.0e-3
