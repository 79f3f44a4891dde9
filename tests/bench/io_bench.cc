// Cache I/O timings: what every stage pays to store and load a frame.
//   BM_EncodeDepthExr   a 640x480 float depth image to uncompressed EXR bytes (the cache's format)
//   BM_DecodeDepthExr   and back
//   BM_ReadFile         TryReadFile of a 1.2 MB file (page cache warm)
// Run: io_bench --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
#include <benchmark/benchmark.h>

#include <cstdio>
#include <filesystem>
#include <random>

#include "pipeline/core/fs.h"
#include "pipeline/core/image_io.h"

namespace recon {
namespace {

cv::Mat Depth() {
  cv::Mat depth(480, 640, CV_32FC1);
  std::mt19937 rng(1);
  std::uniform_real_distribution<float> z(0.5f, 4.0f);
  for (int v = 0; v < depth.rows; ++v)
    for (int u = 0; u < depth.cols; ++u) depth.at<float>(v, u) = z(rng);
  return depth;
}

void BM_EncodeDepthExr(benchmark::State& state) {
  const cv::Mat depth = Depth();
  for (auto _ : state) benchmark::DoNotOptimize(EncodeDepthExr(depth, false));
}
BENCHMARK(BM_EncodeDepthExr)->Unit(benchmark::kMillisecond);

void BM_DecodeDepthExr(benchmark::State& state) {
  const std::string bytes = EncodeDepthExr(Depth(), false);
  cv::Mat out;
  std::string error;
  for (auto _ : state) benchmark::DoNotOptimize(DecodeDepthExr(bytes, &out, &error));
}
BENCHMARK(BM_DecodeDepthExr)->Unit(benchmark::kMillisecond);

void BM_ReadFile(benchmark::State& state) {
  const std::filesystem::path path = std::filesystem::temp_directory_path() / "recon_io_bench.bin";
  WriteFile(path, std::string(1228800 + 1000, 'x'), false);
  for (auto _ : state) benchmark::DoNotOptimize(TryReadFile(path));
  std::filesystem::remove(path);
}
BENCHMARK(BM_ReadFile)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace recon

BENCHMARK_MAIN();
