# session.yaml template for the kinect_v1_raw preset (Kinect v1 / PrimeSense depth not registered by the
# driver): copy it beside a session's data as session.yaml (or set decode.sensor=kinect_v1_raw). TYPICAL
# VALUES ONLY (N. Burrus' published Kinect calibration): replace them with your own calibration.
format: tum
camera: {width: 640, height: 480, fx: 529.215, fy: 525.563, cx: 328.942, cy: 267.48, dist: [0.2646, -0.8383, 0.0024, 0.0009, 0.9205]}
depth_camera: {width: 640, height: 480, fx: 594.214, fy: 591.04, cx: 339.307, cy: 242.739, dist: [-0.2639, 0.9991, -0.00076, 0.0053, -1.0358]}
depth_to_colour:              # the IR (depth) camera's pose in the RGB camera's frame (p_colour = R p_depth + t)
  rotation: [0.99984629, 0.00126354, -0.01748723, -0.00147791, 0.99992386, -0.01225138, 0.01747042, 0.01227534, 0.99977202]
  translation: [0.019985, -0.000744, -0.010917]  # m
depth_scale: 1000             # 16-bit depth units per metre (mm)
