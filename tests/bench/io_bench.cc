// Cache I/O timings: what every stage pays to store and load a frame.
//   BM_EncodeDepthExr   a 640x480 float depth image to uncompressed EXR bytes (the cache's format)
//   BM_DecodeDepthExr   and back
//   BM_ReadFile         TryReadFile of a 1.2 MB file (page cache warm)
//   BM_DecodeTumPng/<decoder>/<file>   a fr3/teddy colour (0) or depth (1) PNG: DecodeImage (0) or
//                                      OpenCV's imdecode (1), side by side
//   BM_ColourBlob/<0 encode, 1 decode>  a teddy colour frame as the cache's RCIM blob
//   BM_DepthBlob/<0 encode, 1 decode>   a teddy depth frame as the cache's RCDZ blob
// Run: io_bench --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
#include <benchmark/benchmark.h>

#include <cstdio>
#include <filesystem>
#include <random>

#include "pipeline/core/fs.h"
#include "pipeline/core/image_io.h"
#include "tests/support/test_support.h"

#include <opencv2/imgcodecs.hpp>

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

void BM_DecodeTumPng(benchmark::State& state) {
  const std::filesystem::path dir = test::SharedDataDir() / "rgbd_dataset_freiburg3_teddy_200frames" /
                                    (state.range(1) == 0 ? "rgb" : "depth");
  std::filesystem::path first;
  for (const auto& e : std::filesystem::directory_iterator(dir))
    if (first.empty() || e.path() < first) first = e.path();
  const std::string bytes = test::ReadFileOrDie(first);
  const cv::Mat buf(1, static_cast<int>(bytes.size()), CV_8UC1, const_cast<char*>(bytes.data()));
  for (auto _ : state) {
    if (state.range(0) == 0) benchmark::DoNotOptimize(DecodeImage(bytes));
    else benchmark::DoNotOptimize(cv::imdecode(buf, cv::IMREAD_UNCHANGED));
  }
}
BENCHMARK(BM_DecodeTumPng)->Args({0, 0})->Args({1, 0})->Args({0, 1})->Args({1, 1})->Unit(benchmark::kMillisecond);

// A fr3/teddy frame as the cache holds it: colour as CV_8UC3, depth as metres (5000 units per metre).
cv::Mat TeddyFrame(bool depth) {
  const std::filesystem::path dir =
      test::SharedDataDir() / "rgbd_dataset_freiburg3_teddy_200frames" / (depth ? "depth" : "rgb");
  std::filesystem::path first;
  for (const auto& e : std::filesystem::directory_iterator(dir))
    if (first.empty() || e.path() < first) first = e.path();
  cv::Mat m = cv::imread(first.string(), cv::IMREAD_UNCHANGED);
  if (depth) m.convertTo(m, CV_32FC1, 1.0 / 5000.0);
  return m;
}

void BM_ColourBlob(benchmark::State& state) {
  const cv::Mat colour = TeddyFrame(false);
  const std::string bytes = EncodeImageBlob(colour);
  for (auto _ : state) {
    if (state.range(0) == 0) benchmark::DoNotOptimize(EncodeImageBlob(colour));
    else benchmark::DoNotOptimize(DecodeImageBlob(bytes));
  }
  state.counters["KB"] = static_cast<double>(bytes.size()) / 1024.0;
}
BENCHMARK(BM_ColourBlob)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

void BM_DepthBlob(benchmark::State& state) {
  const cv::Mat depth = TeddyFrame(true);
  const std::string bytes = EncodeDepthBlob(depth, 5000.0);
  cv::Mat out;
  for (auto _ : state) {
    if (state.range(0) == 0) benchmark::DoNotOptimize(EncodeDepthBlob(depth, 5000.0));
    else benchmark::DoNotOptimize(DecodeDepthBlob(bytes, &out, nullptr));
  }
  state.counters["KB"] = static_cast<double>(bytes.size()) / 1024.0;
}
BENCHMARK(BM_DepthBlob)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace recon

BENCHMARK_MAIN();
