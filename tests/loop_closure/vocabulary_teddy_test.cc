// Place recognition with a vocabulary trained on TUM fr3/teddy (../shared, label shared): how close
// its words are to teddy's and cabinet's descriptors, the cabinet loop retrieved with it (a
// vocabulary of another scene), and Transform / Query timings on a 5,000-image database.
#include <gtest/gtest.h>
#include <opencv2/core.hpp>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <memory>

#include "stages/loop_closure/bow_database.h"
#include "stages/loop_closure/vocabulary.h"
#include "tests/loop_closure/vocabulary_scenes.h"

namespace recon {
namespace {

using test::CabinetLoops;
using test::MeanDistanceToWord;
using test::Seconds;

// The cabinet keyframes (sample_data; low texture, JPEG: ~190 ORB features each, 11k in all) and
// every third frame of teddy (~1000 features each), with a vocabulary trained on teddy.
class VocabularySceneTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    scenes_ = std::make_unique<Scenes>();
    scenes_->cabinet = test::SceneDescriptors(test::CabinetDir(), "associations.txt", 1);
    scenes_->teddy = test::SceneDescriptors(test::TeddyDir(), "associations.txt", 3);
    size_t n = 0;
    for (const cv::Mat& d : scenes_->teddy) n += static_cast<size_t>(d.rows);
    const auto start = std::chrono::steady_clock::now();
    scenes_->teddy_vocabulary = Vocabulary::Train(scenes_->teddy, VocabularyOptions(), 42);
    std::printf("[teddy vocabulary] training on %zu images, %zu descriptors: %.3f s, %zu words\n",
                scenes_->teddy.size(), n, Seconds(start), scenes_->teddy_vocabulary.size());
  }
  static void TearDownTestSuite() { scenes_.reset(); }
  struct Scenes {
    std::vector<cv::Mat> cabinet, teddy;
    Vocabulary teddy_vocabulary;
  };
  static std::unique_ptr<Scenes> scenes_;
};
std::unique_ptr<VocabularySceneTest::Scenes> VocabularySceneTest::scenes_;

// (The cabinet vocabulary's own check, 25 bits on the cabinet keyframes and the loop retrieved, is
// vocabulary_test.cc's VocabularySampleTest.LoopKeyframesRetrieveTheStart.)
TEST_F(VocabularySceneTest, WordsAreNearTheDescriptorsOfBothScenes) {
  ASSERT_EQ(scenes_->cabinet.size(), 58u);
  ASSERT_GE(scenes_->teddy.size(), 60u);
  const double teddy = MeanDistanceToWord(scenes_->teddy_vocabulary, scenes_->teddy);
  const double other = MeanDistanceToWord(scenes_->teddy_vocabulary, scenes_->cabinet);
  std::printf("[quantise] mean distance to the word centre, bits: teddy/teddy %.1f, cabinet/teddy vocabulary %.1f "
              "(random pairs: ~128)\n", teddy, other);
  EXPECT_LT(teddy, 45.0);
  EXPECT_LT(other, 70.0);
}

TEST_F(VocabularySceneTest, VocabularyOfAnotherSceneStillRetrieves) {
  ASSERT_EQ(scenes_->cabinet.size(), 58u);
  ASSERT_GE(scenes_->teddy.size(), 60u);
  const std::vector<int> ranks = CabinetLoops(scenes_->teddy_vocabulary, scenes_->cabinet, "teddy vocabulary");
  const auto found = std::count_if(ranks.begin() + 3, ranks.end(), [](int r) { return r > 0; });
  std::printf("[teddy vocabulary] %ld of keyframes 53-57 retrieve keyframes 0-5 in their top 3\n",
              static_cast<long>(found));
  EXPECT_GE(found, 3);
}

TEST_F(VocabularySceneTest, TransformAndQueryTimings) {
  const Vocabulary& v = scenes_->teddy_vocabulary;
  const std::vector<cv::Mat>& teddy = scenes_->teddy;
  ASSERT_GE(v.size(), 5000u);
  constexpr int kRepeats = 10;
  size_t descriptors = 0;
  std::vector<BowVector> bows;
  auto start = std::chrono::steady_clock::now();
  for (int r = 0; r < kRepeats; ++r)
    for (const cv::Mat& d : teddy) bows.push_back(v.Transform(d)), descriptors += static_cast<size_t>(d.rows);
  const double transform_ms = 1e3 * Seconds(start) / static_cast<double>(bows.size());
  // 5,000 images: teddy's frames again and again (long posting lists: a worst case for the index).
  BowDatabase db(&v);
  for (int i = 0; i < 5000; ++i) db.Add(i, bows[static_cast<size_t>(i) % teddy.size()]);
  start = std::chrono::steady_clock::now();
  size_t returned = 0;
  for (size_t q = 0; q < teddy.size(); ++q) returned += db.Query(bows[q], 10, nullptr).size();
  const double query_ms = 1e3 * Seconds(start) / static_cast<double>(teddy.size());
  std::printf("[timing] %zu words: Transform %.3f ms per image of %zu descriptors; Query over 5000 images %.3f ms\n",
              v.size(), transform_ms, descriptors / bows.size(), query_ms);
  EXPECT_EQ(returned, 10 * teddy.size());
  EXPECT_LT(transform_ms, 5.0);  // loose: the machine is shared; the target is well under 1 ms
  EXPECT_LT(query_ms, 100.0);
}

}  // namespace
}  // namespace recon
