// The vocabulary tree and the BoW database: options, determinism, the blob and its rejection of bad
// bytes, quantisation, the L1 score, the inverted file; place recognition on the TUM fr3/cabinet
// keyframes of sample_data (a loop: keyframes 53-57 come back within 0.5 m and 11 deg of keyframe 0,
// groundtruth.txt) with a vocabulary of the same scene and with one of another scene (fr1/desk).
// The vocabulary trained on fr3/teddy, and the timings on it, are vocabulary_teddy_test.cc (label shared).
#include <gtest/gtest.h>
#include <opencv2/core.hpp>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <memory>
#include <random>

#include "stages/loop_closure/bow_database.h"
#include "stages/loop_closure/vocabulary.h"
#include "tests/loop_closure/vocabulary_scenes.h"

namespace recon {
namespace {

using test::Hamming;

// `images` synthetic images; image i holds `per_image` descriptors drawn around 4 of `clusters` random
// centres (clusters i % clusters ...), each with `flips` random bits flipped.
std::vector<cv::Mat> SyntheticImages(int images, int per_image, int clusters, int flips, uint64_t seed) {
  std::mt19937_64 gen(seed);
  cv::Mat centres(clusters, 32, CV_8UC1);
  for (int r = 0; r < clusters; ++r)
    for (int c = 0; c < 32; ++c) centres.at<uint8_t>(r, c) = static_cast<uint8_t>(gen() & 0xff);
  std::vector<cv::Mat> out;
  for (int i = 0; i < images; ++i) {
    cv::Mat d(per_image, 32, CV_8UC1);
    for (int r = 0; r < per_image; ++r) {
      centres.row((i + r % 4 * 7) % clusters).copyTo(d.row(r));
      for (int f = 0; f < flips; ++f) {
        const int bit = static_cast<int>(gen() % 256);
        d.at<uint8_t>(r, bit / 8) ^= static_cast<uint8_t>(1u << (bit % 8));
      }
    }
    out.push_back(d);
  }
  return out;
}

VocabularyOptions SmallOptions() {
  VocabularyOptions o;
  o.branching = 6;
  o.depth = 3;
  return o;
}

TEST(VocabularyOptionsTest, CheckNamesTheField) {
  const auto key_of = [](const VocabularyOptions& o) {
    try {
      o.Check();
    } catch (const OptionError& e) {
      return e.key();
    }
    return std::string("(none)");
  };
  VocabularyOptions o;
  EXPECT_EQ(key_of(o), "(none)");
  o.branching = 1;
  EXPECT_EQ(key_of(o), "branching");
  o = {}, o.depth = 0;
  EXPECT_EQ(key_of(o), "depth");
  o = {}, o.branching = 64, o.depth = 5;  // 2^30 words
  EXPECT_EQ(key_of(o), "depth");
  o = {}, o.max_descriptors = 0;
  EXPECT_EQ(key_of(o), "max_descriptors");
  o = {}, o.kmeans_iterations = 0;
  EXPECT_EQ(key_of(o), "kmeans_iterations");
  EXPECT_EQ(FieldNames([&](OptionVisitor& v) { o.Describe(v); }),
            (std::vector<std::string>{"branching", "depth", "max_descriptors", "kmeans_iterations"}));
}

TEST(VocabularyTest, SameSeedSameBytesOtherSeedOtherTree) {
  const auto images = SyntheticImages(20, 200, 40, 12, 7);
  const std::string a = Vocabulary::Train(images, SmallOptions(), 1).Serialize();
  EXPECT_EQ(a, Vocabulary::Train(images, SmallOptions(), 1).Serialize());
  EXPECT_NE(a, Vocabulary::Train(images, SmallOptions(), 2).Serialize());
}

TEST(VocabularyTest, TreeShapeAndQuantiseToNearbyCentre) {
  const auto images = SyntheticImages(20, 200, 40, 12, 7);
  const VocabularyOptions o = SmallOptions();
  const Vocabulary v = Vocabulary::Train(images, o, 3);
  EXPECT_GT(v.size(), 40u);   // at least one word per synthetic cluster
  EXPECT_LE(v.size(), 216u);  // k^depth
  EXPECT_EQ(v.training_images(), 20u);
  // A member is 12 bits from its cluster centre and two members ~24 bits apart; distinct clusters ~128.
  double sum = 0;
  int n = 0;
  for (const cv::Mat& m : images)
    for (int r = 0; r < m.rows; ++r) {
      const WordId w = v.Quantise(m.ptr<uint8_t>(r));
      ASSERT_LT(w, v.size());
      const int d = Hamming(m.ptr<uint8_t>(r), v.WordCentre(w));
      EXPECT_LE(d, 40);
      sum += d, ++n;
    }
  EXPECT_LT(sum / n, 20.0);
  for (WordId w = 0; w < v.size(); ++w) EXPECT_GE(v.Idf(w), 0.0);
}

TEST(VocabularyTest, TrainingRejectsBadInput) {
  EXPECT_THROW(Vocabulary::Train({}, VocabularyOptions(), 1), std::invalid_argument);
  EXPECT_THROW(Vocabulary::Train({cv::Mat(4, 16, CV_8UC1, cv::Scalar(0))}, VocabularyOptions(), 1),
               std::invalid_argument);
  VocabularyOptions bad;
  bad.branching = 1;
  EXPECT_THROW(Vocabulary::Train(SyntheticImages(2, 10, 4, 3, 1), bad, 1), OptionError);
  // Identical descriptors only: one word, no endless splitting.
  const Vocabulary one = Vocabulary::Train({cv::Mat(50, 32, CV_8UC1, cv::Scalar(0xa5))}, VocabularyOptions(), 1);
  EXPECT_EQ(one.size(), 1u);
}

TEST(VocabularyTest, TransformIsSortedAndL1Normalised) {
  const auto images = SyntheticImages(20, 200, 40, 12, 7);
  const Vocabulary v = Vocabulary::Train(images, SmallOptions(), 3);
  const BowVector b = v.Transform(images[5]);
  ASSERT_FALSE(b.entries.empty());
  double sum = 0;
  for (size_t i = 0; i < b.entries.size(); ++i) {
    if (i > 0) {
      EXPECT_LT(b.entries[i - 1].first, b.entries[i].first);
    }
    EXPECT_GT(b.entries[i].second, 0.f);
    sum += b.entries[i].second;
  }
  EXPECT_NEAR(sum, 1.0, 1e-5);
  EXPECT_TRUE(v.Transform(cv::Mat()).entries.empty());
  EXPECT_TRUE(Vocabulary().Transform(images[0]).entries.empty());
  EXPECT_THROW(v.Transform(cv::Mat(3, 32, CV_32FC1)), std::invalid_argument);
  EXPECT_THROW(Vocabulary().Quantise(images[0].ptr<uint8_t>(0)), std::logic_error);
}

TEST(VocabularyTest, SerializeRoundTripAndRejection) {
  const auto images = SyntheticImages(20, 200, 40, 12, 7);
  const Vocabulary v = Vocabulary::Train(images, SmallOptions(), 3);
  const std::string blob = v.Serialize();
  ASSERT_EQ(blob.substr(0, 4), "RVOC");
  Vocabulary back;
  std::string error;
  ASSERT_TRUE(Vocabulary::Deserialize(blob, &back, &error)) << error;
  EXPECT_EQ(back.Serialize(), blob);
  EXPECT_EQ(back.size(), v.size());
  EXPECT_EQ(back.branching(), 6);
  EXPECT_EQ(back.depth(), 3);
  for (WordId w = 0; w < v.size(); ++w) EXPECT_EQ(back.Idf(w), v.Idf(w));
  for (const cv::Mat& m : images) {
    const BowVector x = v.Transform(m), y = back.Transform(m);
    EXPECT_EQ(x.entries, y.entries);
  }
  // Truncated anywhere, a byte changed anywhere, trailing bytes: rejected with a reason, `out` untouched.
  for (size_t len : {size_t{0}, size_t{3}, size_t{20}, size_t{40}, blob.size() / 2, blob.size() - 1}) {
    Vocabulary out;
    error.clear();
    EXPECT_FALSE(Vocabulary::Deserialize(std::string_view(blob).substr(0, len), &out, &error)) << len;
    EXPECT_FALSE(error.empty());
    EXPECT_EQ(out.size(), 0u);
  }
  for (size_t pos = 0; pos < blob.size(); pos += std::max<size_t>(1, blob.size() / 97)) {
    std::string bad = blob;
    bad[pos] = static_cast<char>(bad[pos] ^ 0x10);
    EXPECT_FALSE(Vocabulary::Deserialize(bad, &back, &error)) << "byte " << pos;
  }
  EXPECT_FALSE(Vocabulary::Deserialize(blob + "x", &back, &error));
  EXPECT_EQ(back.Serialize(), blob);
}

BowVector Bow(std::vector<std::pair<WordId, float>> e) { return BowVector{std::move(e)}; }

TEST(BowScoreTest, IdentityDisjointSymmetryScale) {
  const BowVector a = Bow({{1, 0.5f}, {2, 0.25f}, {7, 0.25f}});
  const BowVector b = Bow({{2, 0.5f}, {3, 0.25f}, {7, 0.25f}});
  EXPECT_NEAR(Vocabulary::Score(a, a), 1.0, 1e-12);
  EXPECT_EQ(Vocabulary::Score(a, Bow({{3, 1.f}, {9, 2.f}})), 0.0);
  EXPECT_EQ(Vocabulary::Score(a, BowVector()), 0.0);
  EXPECT_EQ(Vocabulary::Score(a, b), Vocabulary::Score(b, a));
  EXPECT_NEAR(Vocabulary::Score(a, b), 0.5, 1e-12);  // sum of min over words 2 and 7: 0.25 + 0.25
  EXPECT_NEAR(Vocabulary::Score(Bow({{1, 2.f}, {2, 1.f}, {7, 1.f}}), b), 0.5, 1e-12);  // normalised first
}

TEST(BowDatabaseTest, QueryRespectsKeepTopKOrderAndScore) {
  Vocabulary vocabulary = Vocabulary::Train(SyntheticImages(20, 200, 40, 12, 7), SmallOptions(), 3);
  ASSERT_GE(vocabulary.size(), 10u);
  BowDatabase db(&vocabulary);
  std::vector<BowVector> vs;
  for (int i = 0; i < 12; ++i) {
    // Image i holds words i .. i+3, so neighbours share up to three words; image 11 shares none with 0.
    BowVector v;
    for (WordId w = static_cast<WordId>(i); w < static_cast<WordId>(i + 4) && w < vocabulary.size(); ++w)
      v.entries.emplace_back(w, 1.f + static_cast<float>(w % 3));
    vs.push_back(v);
    db.Add(100 + i, v);
  }
  db.Add(200, vs[2]);  // a duplicate of image 102's vector: equal score, lower id first
  EXPECT_EQ(db.size(), 13u);
  EXPECT_THROW(db.Add(200, vs[0]), std::invalid_argument);
  EXPECT_THROW(db.Add(300, Bow({{static_cast<WordId>(vocabulary.size()), 1.f}})), std::invalid_argument);
  EXPECT_THROW(db.Add(301, Bow({{3, 1.f}, {2, 1.f}})), std::invalid_argument);

  const auto all = db.Query(vs[2], 100, nullptr);
  ASSERT_FALSE(all.empty());
  EXPECT_EQ(all[0].first, 102);
  EXPECT_EQ(all[1].first, 200);
  EXPECT_EQ(all[0].second, all[1].second);
  for (size_t i = 1; i < all.size(); ++i) EXPECT_GE(all[i - 1].second, all[i].second);
  for (const auto& [id, s] : all) {
    EXPECT_GT(s, 0.0);
    EXPECT_EQ(s, Vocabulary::Score(vs[2], id == 200 ? vs[2] : vs[id - 100])) << id;
    if (id != 200) {
      EXPECT_LE(std::abs(id - 102), 3) << "shares no word with the query";
    }
  }
  const auto kept = db.Query(vs[2], 3, [](int id) { return id % 2 == 1; });
  ASSERT_EQ(kept.size(), 3u);
  for (const auto& r : kept) EXPECT_EQ(r.first % 2, 1);
  std::vector<std::pair<int, double>> odd;  // the same as filtering the full answer
  for (const auto& r : all)
    if (r.first % 2 == 1 && odd.size() < 3) odd.push_back(r);
  EXPECT_EQ(kept, odd);
  EXPECT_TRUE(db.Query(vs[2], 0, nullptr).empty());
  EXPECT_TRUE(db.Query(BowVector(), 5, nullptr).empty());
  EXPECT_EQ(db.Query(vs[2], 2, nullptr).size(), 2u);
}

// The cabinet keyframes (low texture, JPEG: ~190 ORB features each, 11k in all) and the nine fr1/desk
// frames (1000 each; raw images, distortion does not matter to a bag of words), computed once.
class VocabularySampleTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    scenes_ = std::make_unique<Scenes>();
    scenes_->cabinet = test::SceneDescriptors(test::CabinetDir(), "associations.txt", 1);
    scenes_->desk = test::SceneDescriptors(test::DeskDir(), "rgb.txt", 1);
  }
  static void TearDownTestSuite() { scenes_.reset(); }
  struct Scenes {
    std::vector<cv::Mat> cabinet, desk;
  };
  static std::unique_ptr<Scenes> scenes_;
};
std::unique_ptr<VocabularySampleTest::Scenes> VocabularySampleTest::scenes_;

// Keyframes 53-57 are within 0.5 m and 11 deg of keyframe 0 (groundtruth.txt); 50-52 are 20-31 deg off.
TEST_F(VocabularySampleTest, LoopKeyframesRetrieveTheStart) {
  const std::vector<cv::Mat>& cabinet = scenes_->cabinet;
  ASSERT_EQ(cabinet.size(), 58u);
  const auto start = std::chrono::steady_clock::now();
  const Vocabulary v = Vocabulary::Train(cabinet, VocabularyOptions(), 42);
  std::printf("[cabinet] training on the 58 keyframes: %.3f s\n", test::Seconds(start));
  const double own = test::MeanDistanceToWord(v, cabinet);
  std::printf("[quantise] mean distance to the word centre, bits: cabinet/cabinet %.1f (random pairs: ~128)\n", own);
  EXPECT_LT(own, 25.0);
  const std::vector<int> ranks = test::CabinetLoops(v, cabinet, "cabinet");
  ASSERT_EQ(ranks.size(), 8u);
  for (int i = 53; i <= 57; ++i) EXPECT_GT(ranks[i - 50], 0) << "keyframe " << i;
}

// A vocabulary trained on nine frames of another scene (fr1/desk) still finds the cabinet's loop.
TEST_F(VocabularySampleTest, VocabularyOfAnotherSceneStillRetrieves) {
  const std::vector<cv::Mat>& desk = scenes_->desk;
  ASSERT_EQ(desk.size(), 9u);
  size_t n = 0;
  for (const cv::Mat& d : desk) n += static_cast<size_t>(d.rows);
  const Vocabulary v = Vocabulary::Train(desk, VocabularyOptions(), 42);
  const double own = test::MeanDistanceToWord(v, desk), other = test::MeanDistanceToWord(v, scenes_->cabinet);
  std::printf("[desk vocabulary] %zu descriptors, %zu words; mean distance to the word centre, bits: desk %.1f, "
              "cabinet %.1f (random pairs: ~128)\n", n, v.size(), own, other);
  // Measured 6.3 and 62.0 bits (6,005 words for 9,000 descriptors). The bounds are the ones the
  // cabinet vocabulary (about as many words per training descriptor) and the teddy vocabulary (on
  // cabinet) are held to: 25 bits on its own scene, 70 on the other.
  EXPECT_LT(own, 25.0);
  EXPECT_LT(other, 70.0);
  const std::vector<int> ranks = test::CabinetLoops(v, scenes_->cabinet, "desk vocabulary");
  ASSERT_EQ(ranks.size(), 8u);
  const auto found = std::count_if(ranks.begin() + 3, ranks.end(), [](int r) { return r > 0; });
  std::printf("[desk vocabulary] %ld of keyframes 53-57 retrieve keyframes 0-5 in their top 3\n",
              static_cast<long>(found));
  // Measured 4 (53, 54, 56, 57); 3 as for the teddy vocabulary, which finds 3.
  EXPECT_GE(found, 3);
}

}  // namespace
}  // namespace recon
