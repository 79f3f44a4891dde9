# session.yaml template for the kinect_v2 preset (Kinect for Xbox One): copy it beside a session's data as
# session.yaml (or set decode.sensor=kinect_v2). TYPICAL VALUES ONLY: every unit differs, so replace them
# with your own calibration (colour and depth intrinsics, and the depth camera's pose in the colour camera).
# Decode registers depth into the colour camera; decode.colour_scale: 0.5 halves the 1920x1080 colour.
format: tum
camera: {width: 1920, height: 1080, fx: 1081.37, fy: 1081.37, cx: 959.5, cy: 539.5, dist: [0, 0, 0, 0, 0]}
depth_camera: {width: 512, height: 424, fx: 365.456, fy: 365.456, cx: 254.878, cy: 205.395, dist: [0.0905, -0.2733, 0, 0, 0.0941]}
depth_to_colour:              # the depth camera's pose in the colour camera's frame (p_colour = R p_depth + t)
  rotation: [1, 0, 0, 0, 1, 0, 0, 0, 1]   # row-major
  translation: [0.052, 0, 0]  # m
depth_scale: 1000             # 16-bit depth units per metre (mm)
