// Export-stage timings on real 640x480 TUM fr3/teddy frames with their ground-truth poses, on all
// cores (TBB's default):
//   BM_TsdfIntegrate/<voxel mm>   TSDF fusion of every loaded frame into a fresh volume; the counter
//                                 ms_per_frame is the time per frame, blocks the final block count
//   BM_MarchingCubes/<voxel mm>   ExtractMesh of the volume of all loaded frames; triangles counted
//   BM_OctoMapInsert/<voxel mm>/<discretize>/<colour>   OctoMap ray casting of every loaded frame
//                                 (single-threaded); ms_per_frame as above
// The frames come from tests/bench/teddy_frames.h (shared with cloud_bench).
// Run: export_bench --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
#include <benchmark/benchmark.h>
#include <opencv2/imgcodecs.hpp>

#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "pipeline/core/trajectory_io.h"
#include "pipeline/eval/interpolate.h"
#include "stages/export/marching_cubes.h"
#include "stages/export/octomap_writer.h"
#include "stages/export/tsdf.h"
#include "tests/bench/teddy_frames.h"
#include "tests/support/test_support.h"

namespace recon {
namespace {

// ---- Data ------------------------------------------------------------------------------------

constexpr int kFrames = 40;     // frames per iteration
constexpr int kFirstFrame = 0;  // associations.txt rows kFirstFrame, + kFrameStep, ...
constexpr int kFrameStep = 5;

using bench::TeddyIntrinsics;
using PosedFrame = bench::TeddyFrame;

const std::vector<PosedFrame>& Teddy() {
  static const std::vector<PosedFrame> frames = bench::LoadTeddy(kFrames, kFirstFrame, kFrameStep, true);
  return frames;
}

bool HaveData(benchmark::State& state, const std::vector<PosedFrame>& frames) {
  if (!frames.empty()) return true;
  state.SkipWithError("teddy frames not found under the shared data directory");
  return false;
}

TsdfOptions OptionsFor(int voxel_mm) {
  TsdfOptions o;
  o.voxel_size = voxel_mm * 1e-3;
  return o;
}

TsdfVolume Fuse(const std::vector<PosedFrame>& frames, const TsdfOptions& o) {
  TsdfVolume volume(o);
  for (const PosedFrame& f : frames) volume.Integrate(f.depth, f.bgr, TeddyIntrinsics(), f.world_from_cam);
  return volume;
}

// ---- TSDF and mesh ---------------------------------------------------------------------------

void BM_TsdfIntegrate(benchmark::State& state) {
  const std::vector<PosedFrame>& frames = Teddy();
  if (!HaveData(state, frames)) return;
  const TsdfOptions o = OptionsFor(static_cast<int>(state.range(0)));
  size_t blocks = 0;
  for (auto _ : state) {
    const TsdfVolume volume = Fuse(frames, o);
    blocks = volume.blocks();
    benchmark::DoNotOptimize(blocks);
  }
  state.SetItemsProcessed(state.iterations() * static_cast<int64_t>(frames.size()));
  state.counters["ms_per_frame"] = benchmark::Counter(static_cast<double>(state.iterations() * frames.size()) * 1e-3,
                                                      benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
  state.counters["blocks"] = static_cast<double>(blocks);
}
BENCHMARK(BM_TsdfIntegrate)->Arg(10)->Arg(20)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_MarchingCubes(benchmark::State& state) {
  const std::vector<PosedFrame>& frames = Teddy();
  if (!HaveData(state, frames)) return;
  const TsdfVolume volume = Fuse(frames, OptionsFor(static_cast<int>(state.range(0))));
  size_t triangles = 0;
  for (auto _ : state) {
    const Mesh mesh = ExtractMesh(volume, MeshOptions());
    triangles = mesh.size();
    benchmark::DoNotOptimize(triangles);
  }
  state.counters["triangles"] = static_cast<double>(triangles);
  state.counters["blocks"] = static_cast<double>(volume.blocks());
}
BENCHMARK(BM_MarchingCubes)->Arg(10)->Arg(20)->Unit(benchmark::kMillisecond)->UseRealTime();

// ---- OctoMap insertion (stage_export_writers) ----------------------------------------------------
// BM_OctoMapInsert/<voxel mm>/<discretize>/<colour>: every loaded frame ray cast into a fresh map
// (OctoMapOptions defaults otherwise: pixel_stride 8, i.e. 80 x 60 rays, max_range 4 m); counters
// ms_per_frame, and the map's nodes and occupied leaves at the end. /50/0/1 is the default setting.

void BM_OctoMapInsert(benchmark::State& state) {
  const std::vector<PosedFrame>& frames = Teddy();
  if (!HaveData(state, frames)) return;
  OctoMapOptions o;
  o.resolution = static_cast<double>(state.range(0)) * 1e-3;
  o.discretize = state.range(1) != 0;
  o.colour = state.range(2) != 0;
  OctoMapStats stats;
  for (auto _ : state) {
    OctoMapBuilder map(o);
    for (const PosedFrame& f : frames) map.Insert(f.depth, f.bgr, TeddyIntrinsics(), f.world_from_cam);
    state.PauseTiming();
    stats = map.Stats();
    state.ResumeTiming();
  }
  state.SetItemsProcessed(state.iterations() * static_cast<int64_t>(frames.size()));
  state.counters["ms_per_frame"] = benchmark::Counter(static_cast<double>(state.iterations() * frames.size()) * 1e-3,
                                                      benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
  state.counters["nodes"] = static_cast<double>(stats.nodes);
  state.counters["occupied"] = static_cast<double>(stats.occupied_leaves);
}
BENCHMARK(BM_OctoMapInsert)
    ->Args({50, 0, 1})
    ->Args({50, 0, 0})
    ->Args({50, 1, 1})
    ->Args({100, 0, 1})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

}  // namespace
}  // namespace recon

BENCHMARK_MAIN();
