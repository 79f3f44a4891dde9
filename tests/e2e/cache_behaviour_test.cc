// Contracts 1-4 of DESIGN.md, checked through the recon executable and its run manifests.
#include <gtest/gtest.h>

#include <fstream>
#include <thread>

#include "tests/e2e/e2e_support.h"

namespace recon::test {
namespace {

class CacheBehaviourTest : public ::testing::Test {
 protected:
  void SetUp() override { session_ = DeskSession(); }
  CommandResult Run(const std::vector<std::string>& extra = {}) {
    std::vector<std::string> args = {"run", session_.string(), "--work", work_.path().string(), "--name", "desk", "-q"};
    args.insert(args.end(), extra.begin(), extra.end());
    return Recon(args);
  }
  std::filesystem::path session_;
  TempDir work_{"recon-e2e"};
};

TEST_F(CacheBehaviourTest, SecondRunIsAllHits) {
  const CommandResult first = Run();
  ASSERT_EQ(first.exit_code, 0) << first.err;
  const auto a = RunJson(work_.path(), "desk");
  EXPECT_EQ(StageOf(a, "decode")["computed"], 9);
  EXPECT_EQ(StageOf(a, "depth_filter")["computed"], 9);

  const CommandResult second = Run();
  ASSERT_EQ(second.exit_code, 0) << second.err;
  const auto b = RunJson(work_.path(), "desk");
  for (const auto& s : b["stages"]) {
    EXPECT_EQ(s["hits"], s["items"]) << s["name"];
    EXPECT_EQ(s["computed"], 0) << s["name"];
    EXPECT_EQ(s["digest"], StageOf(a, s["name"])["digest"]) << s["name"];
  }
}

// timings.json gives each frame its share of the compute, and a cache hit costs the frame nothing
// but the decode stage's hashing of its input files.
TEST_F(CacheBehaviourTest, TimingsAttributeComputeToFrames) {
  auto timings = [&] {
    return nlohmann::json::parse(ReadFileOrDie(work_.path() / "runs" / "desk" / "timings.json"));
  };
  ASSERT_EQ(Run().exit_code, 0);
  const auto cold = timings();
  ASSERT_EQ(cold["frames"], 9);
  for (const char* stage : {"decode", "depth_filter", "features", "features_3d", "registration", "export"}) {
    ASSERT_TRUE(cold["stages"].contains(stage)) << stage;
    ASSERT_EQ(cold["stages"][stage].size(), 9u) << stage;
    for (size_t f = 0; f < 9; ++f) {
      const double ms = cold["stages"][stage][f];
      // The first frame starts the chain of pairs: no registration work is its own.
      if (std::string(stage) == "registration" && f == 0) EXPECT_EQ(ms, 0.0);
      else EXPECT_GT(ms, 0.0) << stage << " frame " << f;
    }
  }
  for (size_t f = 0; f < 9; ++f) {
    double sum = 0;
    for (const auto& [stage, row] : cold["stages"].items()) sum += row[f].get<double>();
    EXPECT_NEAR(cold["total"][f].get<double>(), sum, 0.01) << f;
  }
  ASSERT_EQ(Run().exit_code, 0);
  const auto warm = timings();
  for (const char* stage : {"depth_filter", "features", "features_3d", "registration", "export"}) {
    if (!warm["stages"].contains(stage)) continue;  // no frame had any work in the stage
    for (size_t f = 0; f < 9; ++f) EXPECT_EQ(warm["stages"][stage][f].get<double>(), 0.0) << stage << " frame " << f;
  }
  for (size_t f = 0; f < 9; ++f) EXPECT_GT(warm["stages"]["decode"][f].get<double>(), 0.0) << "hashing frame " << f;
}

TEST_F(CacheBehaviourTest, FilterOptionRecomputesFilterButNotDecode) {
  ASSERT_EQ(Run().exit_code, 0);
  const auto a = RunJson(work_.path(), "desk");
  const CommandResult r = Run({"--set", "depth_filter.kernel=7"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto b = RunJson(work_.path(), "desk");
  EXPECT_EQ(StageOf(b, "decode")["hits"], 9);
  EXPECT_EQ(StageOf(b, "decode")["computed"], 0);
  EXPECT_EQ(StageOf(b, "decode")["digest"], StageOf(a, "decode")["digest"]);
  EXPECT_EQ(StageOf(b, "depth_filter")["computed"], 9);
  EXPECT_NE(StageOf(b, "depth_filter")["digest"], StageOf(a, "depth_filter")["digest"]);
  // Threads and log level are not part of any key.
  ASSERT_EQ(Run({"--threads", "1", "--set", "run.log_level=error"}).exit_code, 0);
  const auto c = RunJson(work_.path(), "desk");
  for (const auto& s : c["stages"]) EXPECT_EQ(s["computed"], 0) << s["name"];
}

TEST_F(CacheBehaviourTest, ForceRecomputesOnlyTheNamedStage) {
  ASSERT_EQ(Run().exit_code, 0);
  const auto before = TreeDigest(work_.path() / "cache");
  ASSERT_EQ(Run({"--force", "depth_filter"}).exit_code, 0);
  const auto b = RunJson(work_.path(), "desk");
  EXPECT_EQ(StageOf(b, "decode")["computed"], 0);
  EXPECT_EQ(StageOf(b, "depth_filter")["computed"], 9);
  EXPECT_EQ(StageOf(b, "depth_filter")["forced"], 9);
  EXPECT_EQ(TreeDigest(work_.path() / "cache"), before) << "recomputed entries must be bit-identical";
}

TEST_F(CacheBehaviourTest, UntilStopsAfterTheStage) {
  ASSERT_EQ(Run({"--until", "decode"}).exit_code, 0);
  const auto a = RunJson(work_.path(), "desk");
  ASSERT_EQ(a["stages"].size(), 1u);
  EXPECT_EQ(a["stages"][0]["name"], "decode");
  const CommandResult bad = Run({"--until", "decod"});
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_NE(bad.err.find("--until decod: unknown stage"), std::string::npos) << bad.err;
}

// 4 threads on a machine with fewer cores too: TBB then runs more threads than cores, and the
// results must not depend on how they are scheduled.
TEST_F(CacheBehaviourTest, ResultsDoNotDependOnThreadCount) {
  ASSERT_EQ(Run({"--threads", "1"}).exit_code, 0);
  const auto one = TreeDigest(work_.path() / "cache");
  TempDir other("recon-e2e");
  const CommandResult r = Recon(
      {"run", session_.string(), "--work", other.path().string(), "--name", "desk", "--threads", "4", "-q"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(TreeDigest(other.path() / "cache"), one);
  for (const char* output : {"trajectory.txt", "mesh.glb", "map.bt"})
    EXPECT_EQ(ReadFileOrDie(other.path() / "runs" / "desk" / output), ReadFileOrDie(work_.path() / "runs" / "desk" / output))
        << output;
}

TEST_F(CacheBehaviourTest, DamagedEntriesAreDetectedRecomputedAndReported) {
  ASSERT_EQ(Run().exit_code, 0);
  const auto clean = TreeDigest(work_.path() / "cache");
  const auto a = RunJson(work_.path(), "desk");
  // Truncate one decode entry's depth and flip a byte in one depth_filter entry.
  const std::string dkey = StageOf(a, "decode")["keys"][3];
  const std::string fkey = StageOf(a, "depth_filter")["keys"][5];
  const auto dfile = work_.path() / "cache" / "decode" / dkey.substr(0, 2) / dkey / "depth.rcdz";
  const auto ffile = work_.path() / "cache" / "depth_filter" / fkey.substr(0, 2) / fkey / "depth.rcdz";
  std::filesystem::resize_file(dfile, std::filesystem::file_size(dfile) / 2);
  {
    std::fstream f(ffile, std::ios::in | std::ios::out | std::ios::binary);
    f.seekg(200);
    const char c = static_cast<char>(f.get());
    f.seekp(200);
    f.put(static_cast<char>(c ^ 0x40));
  }
  const CommandResult r = Recon({"run", session_.string(), "--work", work_.path().string(), "--name", "desk"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("decode/" + dkey + " is damaged"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("depth_filter/" + fkey + " is damaged"), std::string::npos) << r.err;
  const auto b = RunJson(work_.path(), "desk");
  EXPECT_EQ(b["damaged_entries"], 2);
  EXPECT_EQ(StageOf(b, "decode")["damaged"], 1);
  EXPECT_EQ(StageOf(b, "depth_filter")["damaged"], 1);
  EXPECT_EQ(TreeDigest(work_.path() / "cache"), clean) << "recomputed entries must equal the originals";
}

TEST_F(CacheBehaviourTest, TwoConcurrentRunsBothSucceedWithIdenticalResults) {
  CommandResult r1, r2;
  std::thread t1([&] { r1 = Run({"--threads", "1"}); });
  std::thread t2([&] { r2 = Run({"--threads", "1"}); });
  t1.join();
  t2.join();
  ASSERT_EQ(r1.exit_code, 0) << r1.err;
  ASSERT_EQ(r2.exit_code, 0) << r2.err;
  TempDir solo("recon-e2e");
  ASSERT_EQ(Recon({"run", session_.string(), "--work", solo.path().string(), "-q"}).exit_code, 0);
  EXPECT_EQ(TreeDigest(work_.path() / "cache"), TreeDigest(solo.path() / "cache"));
  EXPECT_TRUE(std::filesystem::is_empty(work_.path() / "cache" / "decode" / ".tmp"));
}

}  // namespace
}  // namespace recon::test
