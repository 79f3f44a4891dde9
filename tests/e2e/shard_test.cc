// One long session sharded (`recon run --frames A:B`, `--pairs A:B`): shards fill the shared cache, a
// full run then finds every per-frame (and pair) entry there, and its outputs are byte-identical to a
// run that never saw a shard. Bad ranges are usage errors before any work.
#include <gtest/gtest.h>

#include "tests/e2e/e2e_support.h"

namespace recon::test {
namespace {

namespace fs = std::filesystem;

const std::vector<std::string> kPerFrame = {"decode", "depth_filter", "features", "features_3d"};

// A synthetic session shared by the tests of this file (made once).
const fs::path& Session() {
  static TempDir dir("recon-shard-session");
  static const fs::path session = [] {
    const fs::path s = dir / "room";
    const CommandResult g = Recon({"synth", s.string(), "--frames", "90"});
    EXPECT_EQ(g.exit_code, 0) << g.err;
    return s;
  }();
  return session;
}

std::vector<std::string> RunArgs(const fs::path& work, const std::vector<std::string>& more) {
  std::vector<std::string> args = {"run", Session().string(), "--work", work.string(), "-q"};
  args.insert(args.end(), more.begin(), more.end());
  return args;
}

void ExpectSameOutputs(const fs::path& a, const fs::path& b) {
  for (const char* file : {"trajectory.txt", "odometry.txt", "edges.json", "loops.json", "mesh.glb", "map.bt"})
    EXPECT_EQ(ReadFileOrDie(a / file), ReadFileOrDie(b / file)) << file;
}

// Three frame shards of unequal length (31, 31, 28 frames), 3D features on every second frame so
// that a shard's selection must continue the session's count; the full run after them computes no
// per-frame entry.
TEST(ShardTest, ThreeFrameShardsThenTheFullRunFindsEveryFrameAndMatchesAPlainRun) {
  TempDir dir("recon-shard");
  const fs::path work = dir / "work", plain = dir / "plain";
  const std::vector<std::string> set = {"--set", "cloud.every=2"};
  for (const char* range : {"0:31", "31:62", "62:"}) {
    std::vector<std::string> more = set;
    more.insert(more.end(), {"--frames", range});
    const CommandResult r = Recon(RunArgs(work, more));
    ASSERT_EQ(r.exit_code, 0) << range << ": " << r.err;
  }
  const auto first = RunJson(work, "room.frames-0-31");
  EXPECT_EQ(first["shard"]["frames"], nlohmann::json({0, 31}));
  EXPECT_EQ(first["until"], "features_3d");
  EXPECT_EQ(StageOf(first, "decode")["items"], 31);
  EXPECT_EQ(StageOf(first, "features_3d")["items"], 16);   // frames 0, 2, ..., 30
  EXPECT_EQ(StageOf(RunJson(work, "room.frames-31-62"), "features_3d")["items"], 15);  // 32, ..., 60
  EXPECT_FALSE(fs::exists(work / "runs" / "room.frames-0-31" / "trajectory.txt"));

  ASSERT_EQ(Recon(RunArgs(work, set)).exit_code, 0);
  const auto full = RunJson(work, "room");
  for (const std::string& stage : kPerFrame) {
    EXPECT_EQ(StageOf(full, stage)["computed"], 0) << stage;
    EXPECT_GT(StageOf(full, stage)["hits"].get<int>(), 0) << stage;
  }
  EXPECT_GT(StageOf(full, "registration")["computed"].get<int>(), 0);
  ASSERT_EQ(Recon(RunArgs(plain, set)).exit_code, 0);
  ExpectSameOutputs(work / "runs" / "room", plain / "runs" / "room");
}

// Registration shards when no pair depends on the one before it (no prediction, no IMU fusion): the
// full run's registration is all hits.
TEST(ShardTest, PairShardsWithoutPredictionLeaveTheFullRunNoPairToRegister) {
  TempDir dir("recon-shard");
  const fs::path work = dir / "work", plain = dir / "plain";
  const std::vector<std::string> set = {"--set", "registration.prediction=none", "--set", "registration.fusion=none"};
  for (const char* range : {"0:40", "40:"}) {
    std::vector<std::string> more = set;
    more.insert(more.end(), {"--pairs", range});
    const CommandResult r = Recon(RunArgs(work, more));
    ASSERT_EQ(r.exit_code, 0) << range << ": " << r.err;
  }
  const auto second = RunJson(work, "room.pairs-40-90");
  EXPECT_EQ(second["until"], "registration");
  EXPECT_EQ(StageOf(second, "decode")["items"], 52);  // frames 38 to 89: each pair's earlier frames too
  EXPECT_TRUE(fs::exists(work / "runs" / "room.pairs-40-90" / "edges.json"));
  EXPECT_FALSE(fs::exists(work / "runs" / "room.pairs-40-90" / "trajectory.txt"));

  ASSERT_EQ(Recon(RunArgs(work, set)).exit_code, 0);
  const auto full = RunJson(work, "room");
  for (const std::string& stage : kPerFrame) EXPECT_EQ(StageOf(full, stage)["computed"], 0) << stage;
  EXPECT_EQ(StageOf(full, "registration")["computed"], 0);
  EXPECT_EQ(StageOf(full, "registration")["hits"], 89);
  ASSERT_EQ(Recon(RunArgs(plain, set)).exit_code, 0);
  ExpectSameOutputs(work / "runs" / "room", plain / "runs" / "room");
}

TEST(ShardTest, BadRangesAndPredictedPairsAreUsageErrorsBeforeAnyWork) {
  TempDir dir("recon-shard");
  const fs::path work = dir / "work";
  const std::vector<std::pair<std::vector<std::string>, std::string>> cases = {
      {{"--frames", "10"}, "--frames 10: expected A:B"},
      {{"--frames", "a:b"}, "expected A:B"},
      {{"--frames", "5:5"}, "the range is empty"},
      {{"--frames", "90:100"}, "the session has 90 frames (0 to 89)"},
      {{"--frames", "0:10", "--until", "registration"}, "--until must be one of decode, depth_filter, features"},
      {{"--frames", "0:10", "--pairs", "0:10"}, "cannot be combined"},
      {{"--pairs", "0:10", "--until", "features"}, "--pairs runs up to registration"},
      {{"--pairs", "0:10"}, "registration.prediction is auto"},
      {{"--pairs", "0:10", "--set", "registration.prediction=none"}, "fuses the IMU"},
  };
  for (const auto& [more, message] : cases) {
    const CommandResult r = Recon(RunArgs(work, more));
    EXPECT_EQ(r.exit_code, 2) << more.front() << " " << more[1] << ": " << r.err;
    EXPECT_NE(r.err.find(message), std::string::npos) << r.err;
  }
  EXPECT_FALSE(fs::exists(work)) << "nothing is computed or written";
}

}  // namespace
}  // namespace recon::test
