#include "tests/loop_closure/vocabulary_scenes.h"

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>

#include "stages/features/orb_features.h"
#include "stages/loop_closure/bow_database.h"
#include "tests/support/test_support.h"

namespace recon::test {

int Hamming(const uint8_t* a, const uint8_t* b) {
  int d = 0;
  for (int i = 0; i < 32; ++i) d += __builtin_popcount(static_cast<unsigned>(a[i] ^ b[i]));
  return d;
}

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

std::filesystem::path CabinetDir() { return SampleDataDir() / "rgbd_dataset_freiburg3_cabinet_keyframes"; }
std::filesystem::path DeskDir() { return SampleDataDir() / "rgbd_dataset_freiburg1_desk_9frames"; }
std::filesystem::path TeddyDir() { return SharedDataDir() / "rgbd_dataset_freiburg3_teddy_200frames"; }

std::vector<cv::Mat> SceneDescriptors(const std::filesystem::path& dir, const std::string& list, int stride) {
  std::ifstream in(dir / list);
  EXPECT_TRUE(in.good()) << "cannot read " << (dir / list);
  std::vector<cv::Mat> out;
  std::string line, rgb;
  for (int k = 0; std::getline(in, line);) {
    if (line.empty() || line[0] == '#' || k++ % stride != 0) continue;
    double t = 0;
    std::istringstream(line) >> t >> rgb;
    const cv::Mat bgr = cv::imread((dir / rgb).string(), cv::IMREAD_COLOR);
    if (bgr.empty()) {
      ADD_FAILURE() << "cannot read " << (dir / rgb);
      return {};
    }
    out.push_back(ExtractOrb(bgr, cv::Mat(), Intrinsics(), OrbOptions()).descriptors);
  }
  return out;
}

double MeanDistanceToWord(const Vocabulary& v, const std::vector<cv::Mat>& images) {
  double sum = 0;
  size_t n = 0;
  for (const cv::Mat& m : images)
    for (int r = 0; r < m.rows; ++r, ++n) {
      const uint8_t* d = m.ptr<uint8_t>(r);
      sum += Hamming(d, v.WordCentre(v.Quantise(d)));
    }
  return n ? sum / static_cast<double>(n) : 0.0;
}

std::vector<int> CabinetLoops(const Vocabulary& vocabulary, const std::vector<cv::Mat>& cabinet, const char* tag) {
  std::vector<BowVector> bows;
  size_t descriptors = 0;
  const auto start = std::chrono::steady_clock::now();
  for (const cv::Mat& d : cabinet) bows.push_back(vocabulary.Transform(d)), descriptors += static_cast<size_t>(d.rows);
  std::printf("[%s] %zu words; Transform %.3f ms per keyframe (%zu descriptors on average)\n", tag, vocabulary.size(),
              1e3 * Seconds(start) / static_cast<double>(cabinet.size()), descriptors / cabinet.size());
  BowDatabase db(&vocabulary);
  for (size_t i = 0; i < bows.size(); ++i) db.Add(static_cast<int>(i), bows[i]);
  std::vector<int> ranks;
  for (int i = 0; i < static_cast<int>(bows.size()); ++i) {
    const auto self = db.Query(bows[i], 2, nullptr);
    EXPECT_EQ(self.at(0).first, i) << tag;
    EXPECT_NEAR(self.at(0).second, 1.0, 1e-6) << tag;
    const auto loop = db.Query(bows[i], 3, [i](int j) { return std::abs(i - j) > kNeighbourhood; });
    if (i < 50) continue;
    int rank = 0;
    std::string line;
    for (size_t r = 0; r < loop.size(); ++r) {
      if (rank == 0 && loop[r].first <= 5) rank = static_cast<int>(r) + 1;
      line += " " + std::to_string(loop[r].first) + " (" + std::to_string(loop[r].second).substr(0, 5) + ")";
    }
    std::printf("[%s] keyframe %d -> %s\n", tag, i, line.c_str());
    ranks.push_back(rank);
  }
  return ranks;
}

}  // namespace recon::test
