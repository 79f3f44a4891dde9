# a config that changes a few keys of several sections
run:
  threads: 2
  log_level: warning
decode:
  sensor: tum_fr1
  max_dt: 0.03
  undistort: no
depth_filter:
  kernel: 3
  fill_holes: true
cloud:
  voxel_levels: [0.05, 0.025]
loop_closure: {keyframe_rotation: 20}
eval:
