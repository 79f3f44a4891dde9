// 3D path timings on real 640x480 TUM fr3/teddy frames, single-threaded. Each iteration processes
// every loaded frame; the counter ms_per_frame is the time per frame, points the mean cloud size.
//   BM_Downsample     back-projection + voxel grid (2 cm)
//   BM_Normals        kd-tree neighbour search + normal estimation
//   BM_Fpfh           FPFH from the neighbour lists and normals
//   BM_Gradient       colour gradients (Park et al. 2017 eq. 10)
//   BM_CloudFeatures  the whole ComputeCloudFeatures
// The frames come from tests/bench/teddy_frames.h (shared with export_bench), loaded once per use.
// Run: cloud_bench --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
#include <benchmark/benchmark.h>
#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "pipeline/core/trajectory_io.h"
#include "pipeline/eval/interpolate.h"
#include "stages/features/cloud_features.h"
#include "stages/features/cloud_steps.h"
#include "stages/registration/global_registration.h"
#include "stages/registration/icp.h"
#include "tests/bench/teddy_frames.h"
#include "tests/support/test_support.h"

namespace recon {
namespace {

// ---- Data ------------------------------------------------------------------------------------

constexpr int kFrames = 8;      // frames per iteration
constexpr int kFirstFrame = 10;  // associations.txt rows kFirstFrame, + kFrameStep, ...
constexpr int kFrameStep = 20;

using bench::LoadTeddy;
using bench::TeddyIntrinsics;
using RgbdFrame = bench::TeddyFrame;

// The frames and the intermediate results of the cloud steps, computed once per process.
struct CloudData {
  Intrinsics K = TeddyIntrinsics();
  CloudOptions options;
  std::vector<RgbdFrame> frames;
  std::vector<cloud::VoxelCloud> voxels;
  std::vector<cloud::Neighbours> neighbours;
  std::vector<std::vector<Eigen::Vector3f>> normals;
  std::vector<std::vector<FpfhDescriptor>> fpfh;
  std::vector<std::vector<int>> usable;
};

const CloudData& Data() {
  static const CloudData data = [] {
    CloudData d;
    d.frames = LoadTeddy(kFrames, kFirstFrame, kFrameStep, false);
    for (const RgbdFrame& f : d.frames) {
      d.voxels.push_back(cloud::Downsample(f.bgr, f.depth, d.K, d.options));
      d.neighbours.push_back(cloud::FindNeighbours(d.voxels.back(), d.options.normal_radius, d.options.fpfh_radius));
      d.normals.push_back(cloud::EstimateNormals(d.voxels.back(), d.neighbours.back(), d.options.normal_radius));
      d.fpfh.push_back(
          cloud::ComputeFpfh(d.voxels.back(), d.normals.back(), d.neighbours.back(), d.options.fpfh_radius));
      d.usable.push_back(cloud::UsablePoints(d.normals.back(), d.fpfh.back()));
    }
    return d;
  }();
  return data;
}

// Per-frame counters: the frame count as items (so time / item = time per frame) and points.
void SetFrameCounters(benchmark::State& state, const CloudData& d) {
  state.SetItemsProcessed(state.iterations() * static_cast<int64_t>(d.frames.size()));
  double points = 0;
  for (const auto& u : d.usable) points += static_cast<double>(u.size());
  state.counters["points"] = points / std::max<size_t>(1, d.frames.size());
  state.counters["ms_per_frame"] = benchmark::Counter(
      static_cast<double>(state.iterations() * d.frames.size()) * 1e-3,
      benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
}

bool HaveData(benchmark::State& state, const CloudData& d) {
  if (!d.frames.empty()) return true;
  state.SkipWithError("teddy frames not found under the shared data directory");
  return false;
}

// ---- Cloud features ---------------------------------------------------------------------------

void BM_Downsample(benchmark::State& state) {
  const CloudData& d = Data();
  if (!HaveData(state, d)) return;
  for (auto _ : state)
    for (const RgbdFrame& f : d.frames) benchmark::DoNotOptimize(cloud::Downsample(f.bgr, f.depth, d.K, d.options));
  SetFrameCounters(state, d);
}
BENCHMARK(BM_Downsample)->Unit(benchmark::kMillisecond);

// The neighbour search belongs here: it serves normals, FPFH and gradients, but normals need it first.
void BM_Normals(benchmark::State& state) {
  const CloudData& d = Data();
  if (!HaveData(state, d)) return;
  for (auto _ : state) {
    for (const cloud::VoxelCloud& v : d.voxels) {
      const cloud::Neighbours nb = cloud::FindNeighbours(v, d.options.normal_radius, d.options.fpfh_radius);
      benchmark::DoNotOptimize(cloud::EstimateNormals(v, nb, d.options.normal_radius));
    }
  }
  SetFrameCounters(state, d);
}
BENCHMARK(BM_Normals)->Unit(benchmark::kMillisecond);

void BM_Fpfh(benchmark::State& state) {
  const CloudData& d = Data();
  if (!HaveData(state, d)) return;
  for (auto _ : state)
    for (size_t k = 0; k < d.frames.size(); ++k)
      benchmark::DoNotOptimize(cloud::ComputeFpfh(d.voxels[k], d.normals[k], d.neighbours[k], d.options.fpfh_radius));
  SetFrameCounters(state, d);
}
BENCHMARK(BM_Fpfh)->Unit(benchmark::kMillisecond);

void BM_Gradient(benchmark::State& state) {
  const CloudData& d = Data();
  if (!HaveData(state, d)) return;
  for (auto _ : state)
    for (size_t k = 0; k < d.frames.size(); ++k)
      benchmark::DoNotOptimize(cloud::ComputeColourGradients(d.voxels[k], d.normals[k], d.neighbours[k],
                                                             d.options.normal_radius, d.usable[k]));
  SetFrameCounters(state, d);
}
BENCHMARK(BM_Gradient)->Unit(benchmark::kMillisecond);

void BM_CloudFeatures(benchmark::State& state) {
  const CloudData& d = Data();
  if (!HaveData(state, d)) return;
  for (auto _ : state)
    for (const RgbdFrame& f : d.frames) benchmark::DoNotOptimize(ComputeCloudFeatures(f.bgr, f.depth, d.K, d.options));
  SetFrameCounters(state, d);
}
BENCHMARK(BM_CloudFeatures)->Unit(benchmark::kMillisecond);

// The PCL classes the steps reproduce (pcl::VoxelGrid, NormalEstimation, FPFHEstimation), for scale.
void BM_DownsamplePcl(benchmark::State& state) {
  const CloudData& d = Data();
  if (!HaveData(state, d)) return;
  for (auto _ : state)
    for (const RgbdFrame& f : d.frames) benchmark::DoNotOptimize(cloud::DownsamplePcl(f.bgr, f.depth, d.K, d.options));
  SetFrameCounters(state, d);
}
BENCHMARK(BM_DownsamplePcl)->Unit(benchmark::kMillisecond);

void BM_NormalsPcl(benchmark::State& state) {
  const CloudData& d = Data();
  if (!HaveData(state, d)) return;
  for (auto _ : state)
    for (const cloud::VoxelCloud& v : d.voxels) benchmark::DoNotOptimize(cloud::EstimateNormalsPcl(v, d.options.normal_radius));
  SetFrameCounters(state, d);
}
BENCHMARK(BM_NormalsPcl)->Unit(benchmark::kMillisecond);

void BM_FpfhPcl(benchmark::State& state) {
  const CloudData& d = Data();
  if (!HaveData(state, d)) return;
  for (auto _ : state)
    for (size_t k = 0; k < d.frames.size(); ++k)
      benchmark::DoNotOptimize(cloud::ComputeFpfhPcl(d.voxels[k], d.normals[k], d.options.fpfh_radius));
  SetFrameCounters(state, d);
}
BENCHMARK(BM_FpfhPcl)->Unit(benchmark::kMillisecond);

// ---- Registration (BM_GlobalRegistration, BM_Icp*: added by their owners below) ----------------

// ICP per pair (stages/registration/icp.h) on the teddy pairs (rows 10 + 20k, 11 + 20k, 1/30 s apart),
// clouds from ComputeCloudFeatures at 2 cm, default IcpOptions, started at the identity. Counters per
// pair: ms_per_pair, fitness, rmse_mm, iterations, ok (fraction), and err_mm / err_deg against the raw
// mocap relative pose. At 1/30 s that error is the mocap's jitter (0.1-0.7 deg between frames), not
// ICP's: an independent brute-force point-to-plane ICP (numpy) lands within 1 mm / 0.02 deg of AlignIcp
// on these pairs, and both fit the clouds better (lower RMSE, higher fitness) than the ground truth.
struct IcpPair {
  CloudFeatures target, source;
  Eigen::Isometry3d T_target_source = Eigen::Isometry3d::Identity();  // ground truth
};

const std::vector<IcpPair>& IcpPairs() {
  static const std::vector<IcpPair> pairs = [] {
    std::vector<IcpPair> out;
    const CloudData& d = Data();
    const std::vector<RgbdFrame> partners = LoadTeddy(kFrames, kFirstFrame + 1, kFrameStep, false);
    const auto dir = test::SharedDataDir() / "rgbd_dataset_freiburg3_teddy_200frames";
    const std::vector<StampedPose> gt = ReadTumTrajectory(dir / "groundtruth.txt");
    for (size_t k = 0; k < d.frames.size() && k < partners.size(); ++k) {
      const auto world_from_a = InterpolatePose(gt, d.frames[k].t, 0.1);
      const auto world_from_b = InterpolatePose(gt, partners[k].t, 0.1);
      if (!world_from_a || !world_from_b) continue;
      IcpPair p;
      p.target = ComputeCloudFeatures(d.frames[k].bgr, d.frames[k].depth, d.K, d.options);
      p.source = ComputeCloudFeatures(partners[k].bgr, partners[k].depth, d.K, d.options);
      p.T_target_source = world_from_a->inverse() * *world_from_b;
      out.push_back(std::move(p));
    }
    return out;
  }();
  return pairs;
}

void RunIcp(benchmark::State& state, const std::string& method) {
  const std::vector<IcpPair>& pairs = IcpPairs();
  if (pairs.empty()) {
    state.SkipWithError("teddy frames or ground truth not found under the shared data directory");
    return;
  }
  IcpOptions options;
  options.method = method;
  double fitness = 0, rmse = 0, iterations = 0, ok = 0, err_m = 0, err_deg = 0;
  for (auto _ : state) {
    for (const IcpPair& p : pairs) {
      const IcpResult r = AlignIcp(p.target, p.source, Eigen::Isometry3d::Identity(), options);
      benchmark::DoNotOptimize(r.T_target_source.data());
      const Eigen::Isometry3d e = p.T_target_source.inverse() * r.T_target_source;
      fitness += r.fitness, rmse += r.rmse, iterations += r.iterations, ok += r.ok;
      err_m += e.translation().norm(), err_deg += Eigen::AngleAxisd(e.linear()).angle() * 180 / 3.14159265358979;
    }
  }
  const double n = static_cast<double>(state.iterations() * pairs.size());
  state.SetItemsProcessed(state.iterations() * static_cast<int64_t>(pairs.size()));
  state.counters["ms_per_pair"] =
      benchmark::Counter(n * 1e-3, benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
  state.counters["fitness"] = fitness / n;
  state.counters["rmse_mm"] = rmse / n * 1e3;
  state.counters["iterations"] = iterations / n;
  state.counters["ok"] = ok / n;
  state.counters["err_mm"] = err_m / n * 1e3;
  state.counters["err_deg"] = err_deg / n;
  double points = 0;
  for (const IcpPair& p : pairs) points += static_cast<double>(p.source.size());
  state.counters["points"] = points / static_cast<double>(pairs.size());
}

void BM_IcpPointToPlane(benchmark::State& state) { RunIcp(state, "point_to_plane"); }
BENCHMARK(BM_IcpPointToPlane)->Unit(benchmark::kMillisecond);

void BM_IcpColoured(benchmark::State& state) { RunIcp(state, "coloured"); }
BENCHMARK(BM_IcpColoured)->Unit(benchmark::kMillisecond);

// Global registration (stages/registration/global_registration.h) per pair of consecutive teddy
// keyframes 10 frames (~0.33 s, up to 0.17 m and 10 deg) apart, rows 10, 20, ..., 180, clouds from
// ComputeCloudFeatures at 2 cm, default GlobalOptions, seed = the pair's index. One benchmark per
// part: the FPFH correspondence search (MatchFpfh), RANSAC on those correspondences (AlignMatches),
// and both (AlignGlobal). Counters per pair: ms_per_pair, correspondences, inliers, draws, ok
// (fraction), and the error against the ground-truth relative pose (mean and max).
struct GlobalPair {
  const CloudFeatures* target;
  const CloudFeatures* source;
  Eigen::Isometry3d T_target_source = Eigen::Isometry3d::Identity();  // ground truth
  std::vector<FeatureMatch> matches;                                 // MatchFpfh with the default options
};

struct GlobalData {
  std::vector<CloudFeatures> clouds;
  std::vector<GlobalPair> pairs;
};

const GlobalData& GlobalPairs() {
  static const GlobalData data = [] {
    GlobalData d;
    const CloudData& cd = Data();
    const std::vector<RgbdFrame> frames = LoadTeddy(18, 10, 10, false);
    const auto dir = test::SharedDataDir() / "rgbd_dataset_freiburg3_teddy_200frames";
    if (frames.empty()) return d;
    const std::vector<StampedPose> gt = ReadTumTrajectory(dir / "groundtruth.txt");
    d.clouds.reserve(frames.size());  // the pairs point into it
    for (const RgbdFrame& f : frames) d.clouds.push_back(ComputeCloudFeatures(f.bgr, f.depth, cd.K, cd.options));
    for (size_t k = 0; k + 1 < frames.size(); ++k) {
      const auto world_from_a = InterpolatePose(gt, frames[k].t, 0.1);
      const auto world_from_b = InterpolatePose(gt, frames[k + 1].t, 0.1);
      if (!world_from_a || !world_from_b) continue;
      GlobalPair p{&d.clouds[k], &d.clouds[k + 1], world_from_a->inverse() * *world_from_b, {}};
      p.matches = MatchFpfh(*p.target, *p.source, GlobalOptions());
      d.pairs.push_back(std::move(p));
    }
    return d;
  }();
  return data;
}

enum class GlobalPart { kCorrespondences, kRansac, kTotal };

void BM_GlobalRegistration(benchmark::State& state, GlobalPart part) {
  const std::vector<GlobalPair>& pairs = GlobalPairs().pairs;
  if (pairs.empty()) {
    state.SkipWithError("teddy frames or ground truth not found under the shared data directory");
    return;
  }
  GlobalOptions options;
  if (const char* f = std::getenv("GLOBAL_DISTINCTIVE")) options.distinctive_fraction = std::atof(f);
  double correspondences = 0, inliers = 0, draws = 0, ok = 0, err_m = 0, err_deg = 0, max_m = 0, max_deg = 0;
  for (auto _ : state) {
    for (size_t k = 0; k < pairs.size(); ++k) {
      const GlobalPair& p = pairs[k];
      if (part == GlobalPart::kCorrespondences) {
        const std::vector<FeatureMatch> m = MatchFpfh(*p.target, *p.source, options);
        benchmark::DoNotOptimize(m.data());
        correspondences += static_cast<double>(m.size());
        continue;
      }
      const GlobalResult r = part == GlobalPart::kRansac ? AlignMatches(*p.target, *p.source, p.matches, options, k)
                                                         : AlignGlobal(*p.target, *p.source, options, k);
      benchmark::DoNotOptimize(r.T_target_source.data());
      const Eigen::Isometry3d e = p.T_target_source.inverse() * r.T_target_source;
      const double deg = Eigen::AngleAxisd(e.linear()).angle() * 180 / 3.14159265358979;
      correspondences += r.correspondences, inliers += r.inliers, draws += r.iterations, ok += r.ok;
      err_m += e.translation().norm(), err_deg += deg;
      max_m = std::max(max_m, e.translation().norm()), max_deg = std::max(max_deg, deg);
    }
  }
  const double n = static_cast<double>(state.iterations() * pairs.size());
  state.SetItemsProcessed(state.iterations() * static_cast<int64_t>(pairs.size()));
  state.counters["ms_per_pair"] =
      benchmark::Counter(n * 1e-3, benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
  state.counters["correspondences"] = correspondences / n;
  if (part == GlobalPart::kCorrespondences) return;
  state.counters["inliers"] = inliers / n;
  state.counters["draws"] = draws / n;
  state.counters["ok"] = ok / n;
  state.counters["err_mm"] = err_m / n * 1e3;
  state.counters["err_deg"] = err_deg / n;
  state.counters["max_err_mm"] = max_m * 1e3;
  state.counters["max_err_deg"] = max_deg;
}
BENCHMARK_CAPTURE(BM_GlobalRegistration, correspondences, GlobalPart::kCorrespondences)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_GlobalRegistration, ransac, GlobalPart::kRansac)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_GlobalRegistration, total, GlobalPart::kTotal)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace recon

BENCHMARK_MAIN();
