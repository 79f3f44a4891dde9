// Contract 2 of DESIGN.md: a run killed with SIGKILL at any moment leaves no entry that reads as
// valid, and the next run completes with cache entries and outputs bit-identical to those of an
// uninterrupted run.
#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <chrono>
#include <random>

#include "tests/e2e/e2e_support.h"

namespace recon::test {
namespace {

class KillTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = new TempDir("recon-kill");
    session_ = root_->path() / "synthetic";
    const CommandResult g = Recon({"synth", session_.string(), "--frames", "40", "--seed", "3", "--set",
                                   "synth.lap_duration=12"});
    ASSERT_EQ(g.exit_code, 0) << g.err;
    const auto t0 = std::chrono::steady_clock::now();
    const CommandResult r = Recon(Args(root_->path() / "reference"));
    ASSERT_EQ(r.exit_code, 0) << r.err;
    reference_seconds_ = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  }
  static void TearDownTestSuite() { delete root_; }

  static std::vector<std::string> Args(const std::filesystem::path& work) {
    return {ReconBinary().string(), "run", session_.string(), "--work", work.string(), "--name", "synthetic", "-q"};
  }
  static CommandResult Recon(const std::vector<std::string>& args) {
    if (!args.empty() && args[0] == ReconBinary().string()) return RunCommand(args);
    return test::Recon(args);
  }

  static TempDir* root_;
  static std::filesystem::path session_;
  static double reference_seconds_;
};

TempDir* KillTest::root_ = nullptr;
std::filesystem::path KillTest::session_;
double KillTest::reference_seconds_ = 0;

TEST_F(KillTest, SigkillAtRandomMomentsThenResumeGivesIdenticalResults) {
  const auto reference_cache = TreeDigest(root_->path() / "reference" / "cache");
  const auto reference_run = RunJson(root_->path() / "reference", "synthetic");
  ASSERT_FALSE(reference_cache.empty());
  std::random_device rd;
  const unsigned seed = rd();
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> moment(0.0, reference_seconds_);
  for (int trial = 0; trial < 4; ++trial) {
    TempDir work("recon-kill-work");
    std::string moments;
    for (int kill = 0; kill < 3; ++kill) {  // up to three kills in a row on the same work dir
      const double at = moment(rng);
      moments += std::to_string(at) + "s ";
      const pid_t pid = SpawnQuiet(Args(work.path()));
      ::usleep(static_cast<useconds_t>(at * 1e6));
      ::kill(pid, SIGKILL);
      int status = 0;
      ::waitpid(pid, &status, 0);
    }
    SCOPED_TRACE("seed " + std::to_string(seed) + ", kills at " + moments);
    const CommandResult r = RunCommand(Args(work.path()));
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const auto run = RunJson(work.path(), "synthetic");
    EXPECT_EQ(run["damaged_entries"], 0) << "a killed writer must never leave an entry that reads as valid";
    EXPECT_EQ(TreeDigest(work.path() / "cache"), reference_cache);
    for (const auto& s : reference_run["stages"]) {
      EXPECT_EQ(StageOf(run, s["name"])["digest"], s["digest"]);
      EXPECT_EQ(StageOf(run, s["name"])["keys"], s["keys"]);
    }
    // Every output file except the manifest (which records timings) is bit-identical.
    auto outputs = TreeDigest(work.path() / "runs");
    auto expected = TreeDigest(root_->path() / "reference" / "runs");
    // Manifest and per-frame timings hold times, which differ from run to run.
    for (const char* varying : {"synthetic/run.json", "synthetic/timings.json"}) {
      outputs.erase(varying);
      expected.erase(varying);
    }
    EXPECT_EQ(outputs, expected);
  }
}

}  // namespace
}  // namespace recon::test
