# recon default configuration: every option, with its default value, unit and meaning.
#
# These are the values built into recon; a file given with `recon run --config FILE` only needs the
# keys it changes, and `--set section.key=value` overrides single keys on the command line.
# Unknown sections or keys and out-of-range values are errors naming the file, line and key.
# `recon run --print-config` prints the effective configuration.
#
# Cache keys: every option of a stage section is part of that stage's cache key (changing it
# recomputes that stage and what depends on it), except those of `run`, which never change results.
#
# decode.sensor presets (intrinsics fx fy cx cy, distortion k1 k2 p1 p2 k3, depth units per metre):
#   tum_fr1     517.3 516.5 318.6 255.3   0.2624 -0.9531 -0.0054 0.0026 1.1633   5000
#   tum_fr2     520.9 521.0 325.1 249.7   0.2312 -0.7849 -0.0033 -0.0001 0.9172  5000
#   tum_fr3     535.4 539.2 320.1 247.6   (images already undistorted)           5000
#   icl_nuim    481.2 480.0 319.5 239.5                                          5000
#   primesense  525.0 525.0 319.5 239.5   (Open3D's default; Redwood)            1000
# With `auto`, a session.yaml beside the data wins, then the folder name (freiburg1/2/3, living_room,
# office_room, icl_nuim), then an Open3D intrinsic JSON; configs/sensors/ has session.yaml templates.
# How the run executes (no effect on results or cache keys).
run:
  threads: 0                       # threads in all; 0 = SLURM_CPUS_PER_TASK if set, else one per core
  log_level: info                  # log verbosity
  evaluate: true                   # evaluate against groundtruth.txt when present

# decode: session folder -> frames (depth in metres, undistorted colour).
decode:
  sensor: auto                     # intrinsics: auto (session.yaml, else folder name) | session | preset
  depth_scale: 0                   # 16-bit depth units per metre; 0 = session/preset/format
  max_dt: 0.02                     # s, colour<->depth association tolerance
  undistort: true                  # remove lens distortion from colour and depth
  on_bad_frame: fail               # undecodable frame: fail (exit 3) | skip
  max_frames: 0                    # use at most this many frames (0 = all)
  stride: 1                        # use every n-th associated frame
  fps: 30                          # Hz, frame rate for layouts without timestamps (Open3D/Redwood)
  colour_scale: 1                  # scale of the decoded colour and depth, e.g. 0.5 for 1920x1080 colour (1 = as recorded)
  mode: auto                       # session kind: auto (from the layout; colour only = mono) | rgbd (colour + depth) | stereo (a pair: depth by section stereo) | mono (colour only: depth ignored, trajectory up to scale)
  groundtruth_frame: auto          # EuRoC ground truth: auto (= body, moved into cam0 by its T_BS) | body | camera

# decode, stereo sessions: rectified pair -> depth (docs/stereo.md).
stereo:
  method: sgbm                     # sgbm (dense semi-global matching) | sparse (ORB matches along the rows)
  min_depth: 0.3                   # m, the nearest depth searched: sets the disparity range f b / min_depth
  block_size: 5                    # px, odd: SGBM's matching block
  uniqueness: 10                   # %: the best match must beat the second best by this margin
  lr_max_diff: 1                   # px: left-right consistency check of SGBM (-1 = off)
  speckle_window: 100              # px: disparity blobs smaller than this are removed (0 = off)
  speckle_range: 2                 # px: disparity variation allowed within one blob
  disparity_sigma: 0.25            # px: disparity noise of the depth noise model, sigma_z = z^2 sigma_d / (f b)
  refine_corners: true             # sgbm: corners take the sparse matcher's sub-pixel disparity where both agree within 1 px
  sparse_features: 2000            # sparse: ORB keypoints per image
  sparse_radius: 2                 # sparse: px, each matched keypoint's depth covers this radius

# depth_filter: invalid-aware median filter with salt-and-pepper peak removal.
depth_filter:
  enabled: true                    # false: pass the decoded depth through untouched
  kernel: 5                        # side of the square median window, px, odd
  peak_threshold: 0.05             # deviation from the window median that makes a peak, fraction of the median
  peak_action: replace             # what a peak becomes: its neighbours' median, or invalid (0)
  mode: peaks                      # peaks: only peaks change; median: classic smoothing
  surface_support: 3               # neighbours agreeing with a candidate that make it a surface, not a peak; 0: off
  min_depth: 0.1                   # valid depth range, lower end, m
  max_depth: 10                    # valid depth range, upper end, m
  min_valid_fraction: 0.3          # valid fraction of the window needed to judge a pixel (centre included)
  fill_holes: false                # fill isolated invalid pixels with their neighbours' median
  fill_min_valid: 0.75             # fraction of the window valid and agreeing with the median needed to fill

# features: ORB keypoints + rBRIEF descriptors per frame, back-projected to 3D.
features:
  max_features: 1000               # keypoints per frame
  levels: 8                        # pyramid levels
  scale_factor: 1.2                # scale between pyramid levels, > 1
  fast_threshold: 20               # FAST threshold, intensity units (0..255)
  edge_threshold: 19               # border without keypoints, px (>= patch radius 15)
  grid_cols: 8                     # bucketing grid columns (cells)
  grid_rows: 6                     # bucketing grid rows (cells)
  min_depth: 0.1                   # m, nearer keypoint depth counts as missing
  max_depth: 10                    # m, farther keypoint depth counts as missing

# features, 3D part: voxel-downsampled coloured cloud, normals, FPFH per keyframe.
cloud:
  every: 1                         # 3D features for every k-th frame, frames
  voxel_size: 0.02                 # voxel grid leaf size, m
  normal_radius: 0.05              # neighbourhood of normals and colour gradients, m
  fpfh_radius: 0.1                 # neighbourhood of FPFH, m
  min_depth: 0.1                   # nearer depth is not used, m
  fpfh: on_demand                  # FPFH when global registration needs them, or in every cloud
  max_depth: 1.8                   # farther depth is not used, m (its range-growing warp biases ICP, docs/registration.md)
  pixel_stride: 1                  # use every n-th pixel in x and y, px
  backend: recon                   # recon: our single-search steps (~15x faster); pcl: PCL's classes

# registration: consecutive frame pairs, predicted (IMU / motion), chained.
registration:
  mode: auto                       # auto (combined; 2d for stereo sessions) | 2d (ORB + RANSAC) | 3d (global registration + ICP) | combined
  prediction: auto                 # pose prediction: auto (imu with a gyro, else motion) | imu | motion | none
  window_matching: true            # match within the predicted window (else brute force)
  second_neighbour: on_failure     # also register (i, i+2): on_failure | always | never
  fusion: auto                     # auto (vote when the session has a gyro) | vote (2d, 3d, IMU trust vote) | none (vision only)
  broken_sigma_translation: 0.5    # m, std of a bridged (broken) edge's translation
  broken_sigma_rotation_rad: 0.5   # rad, std of a bridged (broken) edge's rotation
  gravity_window: 1                # s of IMU data averaged for the initial gravity
  seed: 0                          # RANSAC seed: part of every pair's key, which seeds its samples
  refine: true                     # refine each RANSAC pose by reprojection error in both images
  refine_iterations: 10            # Gauss-Newton iterations of the refinement
  refine_huber_px: 2               # Huber threshold of the refinement, px
  refine_sigma_px: 2               # pixel noise behind the refined pose's information, px
  agree_translation: 0.03          # m: 2d and 3d estimates closer than this (and agree_rotation_deg) agree
  agree_rotation_deg: 2            # degrees, see agree_translation
  fuse: true                       # agreeing 2d and 3d estimates: fuse by information (else take 3d)
  calibrate_2d: true               # fused pairs: grow the 2d covariance by the session's 2d-3d disagreement factor (>= 1)
  variance_factor_3d: 0.2          # calibration factor of the 3d covariance in the re-fusion (measured on synthetic data)
  calibration_min_pairs: 20        # agreeing pairs needed to calibrate; fewer: factor 1

# registration, matching: Hamming matching of ORB descriptors.
matching:
  max_distance: 64                 # largest Hamming distance accepted, bits (of 256)
  ratio: 0.8                       # best / second-best distance must be below this, in (0, 1]; 1 = off
  mutual: true                     # keep only matches that are each other's best
  window_radius: 15                # px, predicted-window search radius, > 0
  min_matches: 40                  # fewer window matches: widen x2, then brute force

# registration, RANSAC: 3-point samples, pairwise-distance pre-check, Umeyama fit.
ransac:
  confidence: 0.999                # probability p that some drawn sample is all inliers, sets the sample count
  max_iterations: 1000             # cap on the 3-point samples drawn, count
  precheck_tolerance: 0.02         # allowed change of a pairwise sample distance between the frames, absolute part, m
  precheck_relative: 0.03          # allowed change of a pairwise sample distance, relative part, fraction of the distance
  min_sample_spread: 0.05          # least distance between sample points and least height of the sample triangle, m
  inlier_distance: 0.02            # 3D inlier threshold at 1 m depth, m; grows with the depth noise model beyond
  inlier_reprojection: 3           # inlier threshold on the reprojection error into frame i, px
  min_inliers: 15                  # fewer inliers than this and the fit fails, count
  refit_rounds: 2                  # refits on all inliers after the sampling, count

# registration, 3D: FPFH correspondences + RANSAC when there is no initial guess.
global:
  mutual: true                     # keep only FPFH correspondences that are each other's nearest neighbour
  distinctive_fraction: 0.5        # fraction of each cloud's points matched: those whose FPFH is farthest from the mean
  max_iterations: 100000           # cap on the 3-point samples drawn, count
  confidence: 0.999                # probability that some drawn sample is all inliers, sets the sample count
  distance_factor: 1.5             # inlier distance as a multiple of the clouds' voxel size, factor
  edge_similarity: 0.9             # pre-check: shorter / longer of each sample distance in the two clouds, least ratio
  min_inliers: 20                  # fewer inlier correspondences and it fails, count

# registration, 3D: point-to-plane or coloured ICP, coarse to fine.
icp:
  method: point_to_plane           # cost: point-to-plane, or Park et al.'s coloured ICP
  voxel_levels: [0.04, 0.02]       # voxel sizes of the levels, coarse to fine, m
  max_iterations: 20               # Gauss-Newton iterations per level
  max_correspondence_factor: 2     # max correspondence distance as a multiple of the level's voxel size, 1
  lambda_geometric: 0.968          # delta of Park et al., weight of the geometric term, 1
  convergence: 0.0001              # a level stops when the update is below this, m and rad
  min_fitness: 0.3                 # fraction of source points with a correspondence needed, 1
  max_rmse: 0.02                   # largest inlier RMSE accepted at the finest level, m
  depth_weighting: true            # weight residuals by the inverse depth-noise variance
  effective_points: 200            # correspondences the information counts as independent, at most

# registration, IMU: low-pass filter, time offset, noise model, velocity from vision.
imu:
  cutoff_hz: 20                    # Hz, -6 dB cutoff of the zero-phase low-pass; 0 = off
  time_offset: 0                   # s, added to IMU timestamps (IMU -> camera clock)
  gyro_density: 0.00017            # rad/s/sqrt(Hz), gyro white noise density
  accel_density: 0.004             # m/s^2/sqrt(Hz), accelerometer white noise density
  gyro_random_walk: 2e-05          # rad/s^2/sqrt(Hz), gyro bias random walk
  accel_random_walk: 0.003         # m/s^3/sqrt(Hz), accelerometer bias random walk
  velocity_span: 0.3               # s, baseline of the vision velocity at a frame
  accel_bias_sigma: 0.05           # m/s^2 per axis, accelerometer bias allowed for (it is not estimated)
  first_calibration: 0.5           # s of chain before the first calibration
  recalibrate_every: 0.5           # s between calibrations, each over the last imu_calibration.window s

# registration, IMU: gyro bias and gravity from the odometry, per window.
imu_calibration:
  window: 2.5                      # s, length of one calibration window (the gyro bias must show; it drifts)
  min_pairs: 10                    # reliable frame pairs a window needs for an estimate
  max_span: 1                      # s, longest chain of pairs in one gyro-bias residual
  vo_rotation_sigma_deg: 0.05      # deg, VO rotation noise per pose
  vo_position_sigma: 0.003         # m, VO position noise per pose
  max_rotation_residual_deg: 1     # deg, gyro-bias residual beyond which a span is dropped and the fit redone
  gravity_magnitude: 9.81          # m/s^2, |g| imposed on the estimate; 0 = keep the estimated norm

# registration, fusion: the three-way trust vote of 2D, 3D and IMU per pair.
vote:
  agree_translation: 0.03          # m, translation difference of agreement
  agree_rotation_deg: 2            # deg, rotation difference of agreement
  mahalanobis_gate: 0              # chi^2 gate (6 dof) on the difference instead of the thresholds; 0 = thresholds
  imu_gap_seconds: 1               # s, longest vision gap the IMU alone bridges
  min_fitness_3d: 0.5              # 3D quality (fitness) a 3D fallback needs
  min_quality_2d: 0.3              # 2D quality (inlier ratio) a 2D fallback needs

# loop_closure: keyframes, candidates (buffer, bag of words, proximity), verification.
loop_closure:
  enabled: true                    # look for loop closures
  keyframe_translation: 0.1        # m moved since the last keyframe
  keyframe_rotation_deg: 10        # degrees turned since the last keyframe
  keyframe_every: 0                # > 0: every k-th frame is a keyframe instead
  buffer_size: 12                  # keyframes sampled uniformly over the session so far
  bow_top_k: 3                     # bag-of-words candidates per keyframe
  min_time_gap: 5                  # s: nearer keyframes are neighbours, not loops
  spatial_radius: 1                # m: spatial candidates within this distance
  spatial_angle_deg: 45            # degrees: and within this viewing angle
  max_candidates: 8                # candidates verified per keyframe, at most
  min_inliers: 40                  # 2D verification: RANSAC inliers needed
  min_fitness: 0.5                 # 3D verification: ICP fitness needed
  drift_translation: 0.1           # odometry drift allowed, fraction of the path
  drift_rotation_deg_per_m: 5      # odometry drift allowed, degrees per metre of path
  drift_floor_translation: 0.3     # m of drift allowed at least
  drift_floor_rotation_deg: 10     # degrees of drift allowed at least
  vocabulary: session              # session (train on the keyframes) or a trained vocabulary file

# loop_closure, appearance: vocabulary tree of binary words (k-majority, TF-IDF).
vocabulary:
  branching: 10                    # k, children per node of the vocabulary tree
  depth: 4                         # levels of the tree; at most branching^depth words (<= 2^24)
  max_descriptors: 200000          # training sample cap, descriptors (uniform deterministic subsample)
  kmeans_iterations: 10            # k-majority centre updates per node

# loop_closure, acceptance: strict single-estimate tests, consistency with the odometry and between loops (PCM).
loop_acceptance:
  strict_2d_min_inliers: 60        # a loop with only a 2D estimate needs this many RANSAC inliers, count
  strict_2d_min_inlier_ratio: 0.6  # and this fraction of its correspondences as inliers, 1
  strict_3d_min_fitness: 0.7       # a loop with only a 3D estimate needs this ICP fitness, fraction of source points
  strict_3d_max_rmse_ratio: 1.25   # and an inlier RMSE at most this multiple of the noise model's, 1
  consistency: true                # each loop against the odometry's covariance, then the largest pairwise consistent set (PCM)
  consistency_confidence: 0.999    # a cycle is consistent below this chi-square(6) quantile, probability

# optimisation: Ceres pose graph over the keyframes, robust loop edges.
optimisation:
  loss: cauchy                     # robust loss on loop edges (others are never robustified)
  loss_scale: 3                    # where the robust loss bends, in whitened-residual units (chi)
  outlier_rejection: prune         # false-loop handling: switch variables, or chi2 pruning
  switch_prior_sigma: 0.25         # std dev of the switch prior, dimensionless
  prune_chi2: 16.8                 # chi2 above which a loop edge is pruned (6 dof)
  prune_rounds: 3                  # prune-and-re-optimise rounds, at most
  max_iterations: 100              # Levenberg-Marquardt iterations per solve, at most
  function_tolerance: 1e-08        # relative cost change that ends a solve
  imu_factors: false               # add preintegrated IMU edges between keyframes (sessions the registration fused with a gyro)
  gravity_factors: auto            # roll/pitch edges from the accelerometer: auto = accelerometer-only sessions
  gravity_sigma_deg: 3             # std dev of one window's gravity direction (at least), and the tilt a quasi-static window may make, deg
  gravity_alignment: vision        # accelerometer-to-camera rotation and time offset: estimated from vision | declared (session.yaml)
  gravity_max_time_offset: 0.1     # s: accelerometer time offsets searched in [-max, +max] by the vision alignment
  gravity_window: 0.2              # s of accelerometer samples around a keyframe
  gravity_max_force_error: 0.5     # m/s^2: windows whose mean force is farther from 9.81 are skipped

# ba: keyframe bundle adjustment (poses and landmarks) after the pose graph.
ba:
  mode: global                     # off | local (overlapping windows along the session) | global (all keyframes) | both
  window: 10                       # keyframes per local window (windows overlap by half)
  covisible: 3                     # following keyframes each keyframe is matched with
  match_radius: 10                 # px: matches within this of the predicted position
  pixel_sigma: 1                   # px, keypoint noise at pyramid level 0
  depth_residual: true             # also weigh the measured depth (Kinect noise model)
  min_observations: 30             # landmark observations a keyframe needs (fewer: held in the probe; median below: not run)
  rounds: 2                        # solves per problem, chi2 outliers removed between them
  max_iterations: 30               # Levenberg-Marquardt iterations per solve

# mono: monocular tracking and mapping (sessions without depth; replaces registration to ba).
mono:
  init_max_frames: 30              # frames tried against one initialisation reference
  init_min_matches: 100            # matches a two-view initialisation needs
  init_min_parallax: 1             # deg, median parallax of the initial points
  pixel_sigma: 1                   # px, keypoint noise at pyramid level 0
  search_radius: 15                # px, landmark projection search radius
  max_distance: 64                 # Hamming distance of a landmark match, bits
  min_inliers: 30                  # PnP inliers a tracked frame needs
  keyframe_ratio: 0.9              # tracked landmarks below this x those of the first frame after the last keyframe: a keyframe
  max_keyframe_gap: 30             # frames since the last keyframe that force one
  local_keyframes: 10              # keyframes of the local map and local BA
  triangulation_neighbours: 5      # previous keyframes a new keyframe triangulates with
  loop_closure: true               # detect loops and correct them with a Sim(3) pose graph
  loop_min_gap: 20                 # keyframes between a loop's ends, at least
  loop_min_inliers: 30             # landmark pairs a loop's Sim(3) needs
  global_ba: true                  # bundle-adjust every keyframe at the end
  max_iterations: 20               # Levenberg-Marquardt iterations per adjustment
  seed: 1                          # RANSAC sampling and vocabulary training

# localize: recon localize, placing a session in a saved run's map.
localize:
  candidates: 5                    # map keyframes verified per tried frame (best bag-of-words scores)
  agree_m: 0.05                    # m: placements agree within this translation
  agree_deg: 3                     # deg: and this rotation
  min_agreeing: 2                  # frames with agreeing placements the session needs to be localised
  appearance_seed: true            # a placement hypothesis must start from an appearance-verified placement (2D+3D or strict 2D), not 3D alone
  stride: 1                        # every stride-th frame is tried against the map (keyframes always)
  solve: rigid                     # rigid: the session moved as one | graph: its keyframe graph may bend

# export: which maps to write, from which frames.
export:
  mesh: true                       # write mesh.glb and mesh.ply (TSDF fusion + marching cubes)
  octomap: true                    # write map.bt, map.ot and occupancy.png/.yaml
  cloud: true                      # write cloud.ply (fused coloured points)
  frame_stride: 1                  # fuse every n-th frame of the trajectory
  cloud_voxel: 0.01                # m, voxel of cloud.ply's downsampling
  cloud_pixel_stride: 2            # px, back-project every n-th pixel into cloud.ply

# export, mesh: TSDF fusion in sparse voxel blocks.
tsdf:
  voxel_size: 0.01                 # voxel side, m
  truncation: 4                    # truncation distance, voxels
  max_depth: 3                     # depth beyond is not integrated, m
  min_depth: 0.1                   # depth nearer is not integrated, m
  block_size: 8                    # voxels per block side (unit of allocation)
  colour: true                     # accumulate colour
  weighting: depth                 # per-measurement weight: depth (1/sigma(z)^2, 1 at 1 m) | constant (1)
  max_weight: 100                  # accumulated weights saturate here
  pixel_stride: 1                  # allocate blocks from every n-th depth pixel, px

# export, mesh: marching cubes and clean-up.
mesh:
  min_weight: 1                    # voxels with less accumulated weight are unobserved
  min_component_triangles: 0       # connected components with fewer triangles are removed; 0: keep all

# export, mesh: the binary glTF 2.0 file.
gltf:
  up_axis: -y                      # up axis of the world frame; rotated onto glTF's +Y (see gltf_writer.h)
  srgb_to_linear: true             # convert sRGB vertex colours to glTF's linear COLOR_0
  double_sided: false              # material.doubleSided: viewers draw back faces too

# export, voxel map: OctoMap by ray casting (.bt, .ot with colour).
octomap:
  resolution: 0.05                 # voxel edge at the finest level, m
  max_range: 4                     # longer measurements only clear free space to here, m
  pixel_stride: 8                  # cast the rays of every n-th pixel in u and v
  prob_hit: 0.7                    # P(occupied) of a voxel holding an endpoint (> 0.5)
  prob_miss: 0.4                   # P(occupied) of a voxel a ray passes through (< 0.5)
  clamp_min: 0.1192                # lower clamping bound of the occupancy probability
  clamp_max: 0.971                 # upper clamping bound of the occupancy probability
  occupancy_threshold: 0.5         # P(occupied) above which a voxel is occupied
  discretize: false                # one ray per endpoint voxel instead of per pixel (faster)
  colour: true                     # also build the coloured tree written as .ot

# export, voxel map: 2D occupancy grid (ROS map_server PNG + YAML).
occupancy:
  up_axis: -y                      # up axis of the world frame; becomes the map's +z
  z_min: -1                        # height slice of the grid, lower end, map frame, m
  z_max: 0.3                       # height slice of the grid, upper end, map frame, m

# Trajectory evaluation against ground truth (TUM RGB-D definitions).
eval:
  max_dt: 0.02                     # association tolerance |t_est - t_gt|, s
  rpe_delta: 1                     # RPE time step between the poses of a pair, s
  sim3: false                      # also estimate a scale when aligning (monocular estimates)
  pair_tolerance_m: 0.05           # registered pairs within this of ground truth are good, m
  pair_tolerance_deg: 3            # and within this, degrees

