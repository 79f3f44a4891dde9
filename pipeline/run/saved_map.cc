#include "pipeline/run/saved_map.h"

#include <fmt/format.h>

#include <cmath>
#include <cstdio>
#include <algorithm>
#include <map>

#include "pipeline/cache/cache.h"
#include "pipeline/core/error.h"
#include "pipeline/core/fs.h"
#include "pipeline/core/log.h"
#include "pipeline/core/cloud_blob.h"
#include "pipeline/core/trajectory_io.h"
#include "pipeline/manifest/run_manifest.h"

namespace recon {

namespace {

const StageRecord& RecordOf(const RunManifest& m, const std::string& stage, const std::filesystem::path& file) {
  const StageRecord* r = m.Stage(stage);
  if (r == nullptr || r->keys.empty())
    throw InputError(fmt::format("{}: the run has no {} stage: not a complete run of the RGB-D pipeline (a map needs "
                                 "its keyframes' features, vocabulary and pose graph)",
                                 file.string(), stage));
  return *r;
}

Digest ParseKey(const std::string& hex, const std::filesystem::path& file, const std::string& what) {
  Digest d;
  if (!Digest::FromHex(hex, &d)) throw InputError(fmt::format("{}: {}: not a cache key: '{}'", file.string(), what, hex));
  return d;
}

}  // namespace

SavedMap LoadSavedMap(const std::filesystem::path& run_dir) {
  SavedMap map;
  map.run_dir = run_dir;
  const std::filesystem::path manifest_file = run_dir / "run.json";
  if (!std::filesystem::is_regular_file(manifest_file))
    throw InputError(fmt::format("{}: file missing (MAP_RUN must be a run folder, WORK/runs/NAME)", manifest_file.string()));
  const ManifestFile mf = ReadManifestFile(manifest_file);
  const RunManifest& m = mf.manifest;
  map.run = m.run;
  if (m.status != "ok")
    throw InputError(fmt::format("{}: status is '{}': not a complete run", manifest_file.string(), m.status));
  if (m.session.is_object() && m.session.value("mono", false))
    throw InputError(fmt::format("{}: a monocular run: its map is up to scale and has no depth to verify a placement "
                                 "with",
                                 manifest_file.string()));
  if (m.work_dir.empty()) throw InputError(manifest_file.string() + ": no work_dir: the run's cache cannot be found");
  const std::filesystem::path cache_root = std::filesystem::path(m.work_dir) / "cache";
  if (!std::filesystem::is_directory(cache_root))
    throw InputError(fmt::format("{}: the run's cache {} is gone", manifest_file.string(), cache_root.string()));
  const StageRecord& features = RecordOf(m, "features", manifest_file);
  const StageRecord& vocabulary = RecordOf(m, "vocabulary", manifest_file);
  RecordOf(m, "optimisation", manifest_file);
  std::map<int, Digest> feature_key;  // session frame -> key
  for (size_t k = 0; k < features.keys.size() && k < features.labels.size(); ++k) {
    int frame = -1;
    if (std::sscanf(features.labels[k].c_str(), "frame %d", &frame) == 1)
      feature_key[frame] = ParseKey(features.keys[k], manifest_file, "features key");
  }
  map.vocabulary_key = ParseKey(vocabulary.keys[0], manifest_file, "vocabulary key");
  std::map<int, Digest> cloud_key;  // session frame -> key of its 3D features (a run in 2D mode has none)
  if (const StageRecord* clouds = m.Stage("features_3d"))
    for (size_t k = 0; k < clouds->keys.size() && k < clouds->labels.size(); ++k) {
      int frame = -1;
      if (std::sscanf(clouds->labels[k].c_str(), "frame %d", &frame) == 1)
        cloud_key[frame] = ParseKey(clouds->keys[k], manifest_file, "features_3d key");
    }
  // The keyframes: the pose graph's nodes, at the poses of the final trajectory.
  const std::filesystem::path graph_file = run_dir / "pose_graph.json";
  if (!std::filesystem::is_regular_file(graph_file)) throw InputError(graph_file.string() + ": file missing");
  nlohmann::json graph;
  try {
    graph = nlohmann::json::parse(ReadInputFile(graph_file));
  } catch (const nlohmann::json::exception& e) {
    throw InputError(fmt::format("{}: not valid JSON: {}", graph_file.string(), e.what()));
  }
  const std::vector<StampedPose> trajectory = ReadTumTrajectory(run_dir / "trajectory.txt");
  std::map<double, Eigen::Isometry3d> at;
  for (const StampedPose& p : trajectory) at[p.t] = p.world_from_cam;
  for (const auto& n : graph.value("nodes", nlohmann::json::array())) {
    const int id = n.value("id", -1);
    const double t = n.value("t", 0.0);
    auto it = at.lower_bound(t - 1e-6);
    if (it == at.end() || std::abs(it->first - t) > 1e-6 || !feature_key.count(id)) continue;
    map.frames.push_back(id);
    map.times.push_back(t);
    map.poses.push_back(it->second);
    map.feature_keys.push_back(feature_key.at(id));
    map.cloud_keys.push_back(cloud_key.count(id) ? cloud_key.at(id) : Digest());
  }
  if (map.frames.empty()) throw InputError(graph_file.string() + ": no keyframe with a pose in trajectory.txt");
  Logger quiet(LogLevel::kError);
  const Cache cache(cache_root, &quiet);
  for (size_t k = 0; k < map.frames.size(); ++k) {
    const auto entry = cache.Lookup("features", map.feature_keys[k]);
    FrameFeatures f;
    std::string error;
    if (!entry || !DecodeFeatures(entry->File("orb.bin"), &f, &error))
      throw InputError(fmt::format("{}: the features of keyframe {} are not in its cache {} (removed by recon gc?)",
                                   manifest_file.string(), map.frames[k], cache_root.string()));
    map.features.push_back(std::move(f));
    std::optional<CloudFeatures> cloud;
    if (cloud_key.count(map.frames[k])) {
      const auto c = cache.Lookup("features_3d", map.cloud_keys[k]);
      CloudFeatures decoded;
      if (!c || !DecodeCloud(c->File("cloud.bin"), &decoded, &error))
        throw InputError(fmt::format("{}: the 3D features of keyframe {} are not in its cache {} (removed by recon gc?)",
                                     manifest_file.string(), map.frames[k], cache_root.string()));
      cloud = std::move(decoded);
    }
    map.clouds.push_back(std::move(cloud));
  }
  const auto voc = cache.Lookup("vocabulary", map.vocabulary_key);
  if (!voc) throw InputError(fmt::format("{}: the run's vocabulary is not in its cache {}", manifest_file.string(),
                                         cache_root.string()));
  map.vocabulary_bytes = std::string(voc->File("vocabulary.bin"));
  const nlohmann::json& k = m.session.value("intrinsics", nlohmann::json::object());
  map.intrinsics = Intrinsics::Of(k.value("width", 640), k.value("height", 480), k.value("fx", 525.0),
                                  k.value("fy", 525.0), k.value("cx", 319.5), k.value("cy", 239.5));
  std::vector<float> depths;
  for (const FrameFeatures& f : map.features)
    for (size_t k = 0; k < f.size(); ++k)
      if (f.has_depth[k]) depths.push_back(f.points[k].z());
  if (!depths.empty()) {
    std::nth_element(depths.begin(), depths.begin() + depths.size() / 2, depths.end());
    map.view_distance_m = depths[depths.size() / 2];
  }
  map.trajectory = trajectory;
  // The map session's ground truth, when it has one in the TUM format (to measure a localised
  // session in the map's frame).
  if (m.session.is_object() && m.session.value("groundtruth", nlohmann::json()).is_string()) {
    const std::filesystem::path gt =
        std::filesystem::path(m.session.value("path", std::string())) / m.session["groundtruth"].get<std::string>();
    if (m.session.value("format", std::string()) != "7scenes" && std::filesystem::is_regular_file(gt)) {
      try {
        map.groundtruth = ReadTumTrajectory(gt);
      } catch (const InputError&) {
        map.groundtruth.clear();  // unreadable: the localised session is not measured in the map's frame
      }
    }
  }
  return map;
}

}  // namespace recon
