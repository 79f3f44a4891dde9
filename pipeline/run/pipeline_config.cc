#include "pipeline/run/pipeline_config.h"

namespace recon {

void RunOptions::Describe(OptionVisitor& v) {
  v.Field("threads", &threads, NotInKey(Range(0, 1024)).Doc("threads in all; 0 = SLURM_CPUS_PER_TASK if set, else one per core"));
  v.Field("log_level", &log_level, NotInKey(OneOf({"debug", "info", "warning", "error"})).Doc("log verbosity"));
  v.Field("evaluate", &evaluate, NotInKey().Doc("evaluate against groundtruth.txt when present"));
}

void RunOptions::Check() const { CheckSpecs(*this); }

ConfigLoader MakeConfigLoader(PipelineConfig* c) {
  return ConfigLoader({
      MakeSection("run", "How the run executes (no effect on results or cache keys).", &c->run),
      MakeSection("decode", "decode: session folder -> frames (depth in metres, undistorted colour).", &c->decode),
      MakeSection("stereo", "decode, stereo sessions: rectified pair -> depth (semi-global or sparse matching).",
                  &c->decode.stereo),
      MakeSection("depth_filter", "depth_filter: invalid-aware median filter with salt-and-pepper peak removal.",
                  &c->depth_filter),
      MakeSection("features", "features: ORB keypoints + rBRIEF descriptors per frame, back-projected to 3D.",
                  &c->features),
      MakeSection("cloud", "features, 3D part: voxel-downsampled coloured cloud, normals, FPFH per keyframe.",
                  &c->cloud),
      MakeSection("registration", "registration: consecutive frame pairs, predicted (IMU / motion), chained.",
                  &c->registration),
      MakeSection("matching", "registration, matching: Hamming matching of ORB descriptors.", &c->matching),
      MakeSection("ransac", "registration, RANSAC: 3-point samples, pairwise-distance pre-check, Umeyama fit.",
                  &c->ransac),
      MakeSection("global", "registration, 3D: FPFH correspondences + RANSAC when there is no initial guess.",
                  &c->global),
      MakeSection("icp", "registration, 3D: point-to-plane or coloured ICP, coarse to fine.", &c->icp),
      MakeSection("imu", "registration, IMU: low-pass filter, time offset, noise model, velocity from vision.",
                  &c->fusion.imu),
      MakeSection("imu_calibration", "registration, IMU: gyro bias and gravity from the odometry, per window.",
                  &c->fusion.calibration),
      MakeSection("vote", "registration, fusion: the three-way trust vote of 2D, 3D and IMU per pair.", &c->fusion.vote),
      MakeSection("loop_closure", "loop_closure: keyframes, candidates (buffer, bag of words, proximity), verification.",
                  &c->loop_closure),
      MakeSection("vocabulary", "loop_closure, appearance: vocabulary tree of binary words (k-majority, TF-IDF).",
                  &c->vocabulary),
      MakeSection("loop_acceptance",
                  "loop_closure, acceptance: strict single-estimate tests, consistency with the odometry and between "
                  "loops (PCM).",
                  &c->loop_acceptance),
      MakeSection("optimisation", "optimisation: Ceres pose graph over the keyframes, robust loop edges.",
                  &c->optimisation),
      MakeSection("ba", "ba: keyframe bundle adjustment (poses and landmarks) after the pose graph.", &c->ba),
      MakeSection("mono", "mono: monocular tracking and mapping (sessions without depth; replaces registration to ba).", &c->mono),
      MakeSection("localize", "localize: recon localize, placing a session in a saved run's map.", &c->localize),
      MakeSection("export", "export: which maps to write, from which frames.", &c->exporting.export_options),
      MakeSection("tsdf", "export, mesh: TSDF fusion in sparse voxel blocks.", &c->exporting.tsdf),
      MakeSection("mesh", "export, mesh: marching cubes and clean-up.", &c->exporting.mesh),
      MakeSection("gltf", "export, mesh: the binary glTF 2.0 file.", &c->exporting.gltf),
      MakeSection("octomap", "export, voxel map: OctoMap by ray casting (.bt, .ot with colour).", &c->exporting.octomap),
      MakeSection("occupancy", "export, voxel map: 2D occupancy grid (ROS map_server PNG + YAML).",
                  &c->exporting.occupancy),
      MakeSection("eval", "Trajectory evaluation against ground truth (TUM RGB-D definitions).", &c->eval),
  });
}

ConfigLoader LoadConfig(PipelineConfig* config, const std::filesystem::path& config_file,
                        const std::vector<std::string>& sets) {
  ConfigLoader loader = MakeConfigLoader(config);
  if (!config_file.empty()) loader.ApplyFile(config_file);
  for (const std::string& s : sets) loader.ApplySet(s);
  loader.CheckAll();
  return loader;
}

}  // namespace recon
