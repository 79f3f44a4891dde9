// Run folders are published atomically (pipeline/run/run_folder.h): a run that fails in any stage
// leaves the previous complete run byte-identical, keeps its own error and partial outputs in
// runs/NAME.failed, and a later success removes that; a run stopped early (--until) publishes only
// what it produced. The failures are real ones (a junk vocabulary file, a full disk on a tmpfs) or a
// write failure injected into one stage's cache writes (RECON_INJECT_WRITE_FAILURE).
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdlib>
#include <fstream>

#include "tests/e2e/e2e_support.h"

namespace recon::test {
namespace {

namespace fs = std::filesystem;

class RunFolderTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const CommandResult good = Run({});
    ASSERT_EQ(good.exit_code, 0) << good.err;
    run_before_ = TreeDigest(run_dir());
    ASSERT_TRUE(run_before_.count("run.json") && run_before_.count("mesh.glb")) << "the first run is not complete";
  }

  fs::path work() const { return root_.path() / "work"; }
  fs::path run_dir() const { return work() / "runs" / "r"; }
  fs::path failed_dir() const { return work() / "runs" / "r.failed"; }

  CommandResult Run(const std::vector<std::string>& extra) {
    std::vector<std::string> args = {"run", DeskSession().string(), "--work", work().string(), "--name", "r", "-q"};
    args.insert(args.end(), extra.begin(), extra.end());
    return Recon(args);
  }

  // A run with the cache writes of `stage` failing as on a full disk.
  CommandResult RunWithWriteFailure(const std::string& stage, const std::vector<std::string>& extra) {
    ::setenv("RECON_INJECT_WRITE_FAILURE", stage.c_str(), 1);
    const CommandResult r = Run(extra);
    ::unsetenv("RECON_INJECT_WRITE_FAILURE");
    return r;
  }

  // The attempt failed with `code` in `stage`; runs/r is byte-identical to the first run's; the failed
  // attempt's record names the stage and the error.
  void ExpectPreviousRunKept(const CommandResult& r, int code, const std::string& stage, const std::string& needle) {
    EXPECT_EQ(r.exit_code, code) << r.err;
    EXPECT_NE(r.err.find(needle), std::string::npos) << r.err;
    EXPECT_EQ(TreeDigest(run_dir()), run_before_) << "the previous run's folder changed";
    ASSERT_TRUE(fs::exists(failed_dir() / "run.failed.json")) << "no record of the failed attempt";
    EXPECT_FALSE(fs::exists(failed_dir() / "run.json"));
    const auto failed = nlohmann::json::parse(ReadFileOrDie(failed_dir() / "run.failed.json"));
    EXPECT_EQ(failed["status"], "failed");
    EXPECT_EQ(failed["error"]["stage"], stage);
    EXPECT_EQ(failed["error"]["exit_code"], code);
    EXPECT_NE(failed["error"]["message"].get<std::string>().find(needle), std::string::npos) << failed["error"];
    // No staging folder is left behind.
    for (const auto& e : fs::directory_iterator(work() / "runs"))
      EXPECT_EQ(e.path().filename().string().find(".tmp"), std::string::npos) << e.path();
  }

  TempDir root_{"recon-runfolder"};
  std::map<std::string, std::string> run_before_;
};

// The scenario of the bug report: a new depth-filter option and a junk vocabulary file fail in the
// vocabulary stage; before, runs/r then held the new trajectory and meshes beside the old run.json.
TEST_F(RunFolderTest, FailedRunLeavesThePreviousRunByteIdenticalAndALaterSuccessClearsTheFailure) {
  const fs::path junk = root_.path() / "junk.voc";
  std::ofstream(junk) << "not a vocabulary\n";
  const CommandResult r = Run({"--set", "depth_filter.kernel=7", "--set", "loop_closure.vocabulary=" + junk.string()});
  ExpectPreviousRunKept(r, 3, "vocabulary", "junk.voc");
  // What the failed attempt produced before it failed is kept beside its record.
  EXPECT_TRUE(fs::exists(failed_dir() / "trajectory.txt"));
  EXPECT_FALSE(fs::exists(failed_dir() / "mesh.glb"));

  // inspect shows the complete run and the failed attempt.
  const CommandResult inspect = Recon({"inspect", work().string(), "--json"});
  ASSERT_EQ(inspect.exit_code, 0) << inspect.err;
  const auto runs = nlohmann::json::parse(inspect.out)["runs"];
  ASSERT_EQ(runs.size(), 1u) << runs.dump(1);
  EXPECT_EQ(runs[0]["name"], "r");
  EXPECT_EQ(runs[0]["status"], "ok");
  EXPECT_EQ(runs[0]["last_failure"]["stage"], "vocabulary");
  EXPECT_NE(runs[0]["last_failure"]["message"].get<std::string>().find("junk.voc"), std::string::npos);
  const CommandResult text = Recon({"inspect", work().string()});
  EXPECT_NE(text.out.find("a later attempt failed in vocabulary (exit 3)"), std::string::npos) << text.out;

  // A later success replaces runs/r and removes runs/r.failed.
  const CommandResult again = Run({"--set", "depth_filter.kernel=7"});
  ASSERT_EQ(again.exit_code, 0) << again.err;
  EXPECT_FALSE(fs::exists(failed_dir()));
  EXPECT_FALSE(fs::exists(work() / "runs" / "r.prev"));
  EXPECT_EQ(RunJson(work(), "r")["config"]["depth_filter"]["kernel"], 7);
  EXPECT_NE(TreeDigest(run_dir()), run_before_);
}

// Every stage after decode, failing while it writes its results (as on a full disk): exit code 4,
// the previous run untouched, and nothing already in the cache lost.
TEST_F(RunFolderTest, WriteFailureInEveryStageAfterDecodeLeavesThePreviousRunAndTheCache) {
  const std::map<std::string, std::string> cache_before = TreeDigest(work() / "cache");
  struct Case {
    const char* cache_stage;  // whose writes fail
    const char* force;        // what is recomputed, so that it writes
    const char* stage;        // the stage the failure record names
  };
  for (const Case& c : {Case{"depth_filter", "depth_filter", "depth_filter"}, Case{"features", "features", "features"},
                        Case{"features_3d", "features_3d", "features_3d"},
                        Case{"registration", "registration", "registration"},
                        Case{"vocabulary", "vocabulary", "vocabulary"},
                        Case{"optimisation", "optimisation", "optimisation"}, Case{"export", "export", "export"}}) {
    SCOPED_TRACE(c.cache_stage);
    ExpectPreviousRunKept(RunWithWriteFailure(c.cache_stage, {"--force", c.force}), 4, c.stage, "injected failure");
    EXPECT_EQ(TreeDigest(work() / "cache"), cache_before) << "a cache entry was lost or changed";
  }
  // And the same stage forced without the failure succeeds and publishes an identical run (only the
  // manifest and the per-frame timings hold times).
  ASSERT_EQ(Run({"--force", "export"}).exit_code, 0);
  EXPECT_FALSE(fs::exists(failed_dir()));
  auto after = TreeDigest(run_dir()), before = run_before_;
  for (const char* varying : {"run.json", "timings.json"}) {
    after.erase(varying);
    before.erase(varying);
  }
  EXPECT_EQ(after, before);
}

// A real full disk: the work directory on a small tmpfs (in a private mount namespace, so that the
// test needs no privileges and leaves no mount behind) with room for the cache but not for a new
// export. The run fails with exit code 4 naming ENOSPC, and the previous run is byte-identical.
TEST_F(RunFolderTest, DiskFullDuringExportLeavesThePreviousRun) {
  const fs::path out = root_.path() / "after";
  const fs::path mnt = root_.path() / "mnt";
  fs::create_directories(mnt);
  uintmax_t used = 0;
  for (const auto& e : fs::recursive_directory_iterator(work()))
    if (e.is_regular_file()) used += (e.file_size() + 4095) / 4096 * 4096;
  // Room for the copy, the small early outputs and a little more: not for the TSDF and the meshes.
  const uintmax_t size_kib = used / 1024 + 512;
  const std::string script =
      "set -u; mount -t tmpfs -o size=" + std::to_string(size_kib) + "k tmpfs '" + mnt.string() + "' || exit 90; " +
      "cp -a '" + work().string() + "/.' '" + mnt.string() + "/' || exit 91; '" + ReconBinary().string() + "' run '" +
      DeskSession().string() + "' --work '" + mnt.string() + "' --name r -q --set tsdf.voxel_size=0.004; rc=$?; " +
      "df -k '" + mnt.string() + "' >&2; cp -a '" + mnt.string() + "/runs' '" + out.string() + "' || exit 92; exit $rc";
  const CommandResult r = RunCommand({"unshare", "--map-root-user", "--mount", "sh", "-c", script});
  ASSERT_LT(r.exit_code, 90) << r.err;
  EXPECT_EQ(r.exit_code, 4) << r.err;
  EXPECT_NE(r.err.find("No space left on device"), std::string::npos) << r.err;
  EXPECT_EQ(TreeDigest(out / "r"), run_before_) << "the previous run's folder changed";
  ASSERT_TRUE(fs::exists(out / "r.failed" / "run.failed.json")) << r.err;
  const auto failed = nlohmann::json::parse(ReadFileOrDie(out / "r.failed" / "run.failed.json"));
  EXPECT_EQ(failed["error"]["stage"], "export");
  EXPECT_EQ(failed["error"]["exit_code"], 4);
}

// --until publishes what the run produced and nothing of the previous run's later stages.
TEST_F(RunFolderTest, RunStoppedEarlyHoldsOnlyItsOwnOutputs) {
  const CommandResult r = Run({"--until", "registration"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  for (const char* later : {"mesh.glb", "map.bt", "loops.json", "pose_graph.json", "cloud.ply"})
    EXPECT_FALSE(fs::exists(run_dir() / later)) << later << " is the previous run's";
  for (const char* own : {"run.json", "trajectory.txt", "edges.json", "eval.json", "config.yaml"})
    EXPECT_TRUE(fs::exists(run_dir() / own)) << own;
  EXPECT_EQ(RunJson(work(), "r")["until"], "registration");
  // The report reads the run as it is: no 3D view, and it says why.
  const CommandResult report = Recon({"report", run_dir().string()});
  ASSERT_EQ(report.exit_code, 0) << report.err;
  EXPECT_TRUE(fs::exists(run_dir() / "report.html"));
}

// --until names the last stage that runs: features (2D) stops before the keyframe clouds.
TEST_F(RunFolderTest, UntilFeaturesStopsBeforeTheThreeDFeatures) {
  const CommandResult r = Run({"--until", "features", "--force", "all"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json run = RunJson(work(), "r");
  std::vector<std::string> stages;
  for (const auto& s : run["stages"]) stages.push_back(s["name"]);
  EXPECT_EQ(stages, (std::vector<std::string>{"decode", "depth_filter", "features"}));
}

// compare --fail-on: a rule whose metric is missing fails the gate (exit 5) unless written METRIC?,
// and a gate on runs/r whose latest attempt failed does not judge the older complete run.
TEST_F(RunFolderTest, FailOnTreatsMissingMetricsAndStaleRunsAsFailures) {
  const fs::path junk = root_.path() / "junk.voc";
  std::ofstream(junk) << "junk\n";
  ASSERT_EQ(Run({"--set", "loop_closure.vocabulary=" + junk.string()}).exit_code, 3);
  const std::string a = run_dir().string(), failed = failed_dir().string();

  CommandResult c = Recon({"compare", a, failed, "--fail-on", "ate_increase>10%,stage_changed=decode", "-q"});
  EXPECT_EQ(c.exit_code, 5) << c.err;
  EXPECT_NE(c.err.find("ate_increase>10%: MISSING (run B failed in vocabulary"), std::string::npos) << c.err;
  EXPECT_NE(c.out.find("stage_changed=decode: ok"), std::string::npos) << c.out;

  c = Recon({"compare", a, failed, "--fail-on", "ate_increase?>10%,stage_changed=decode", "-q"});
  EXPECT_EQ(c.exit_code, 0) << c.err;
  EXPECT_NE(c.out.find("ate_increase?>10%: not evaluated"), std::string::npos) << c.out;

  // runs/r itself is the older complete run, and runs/r.failed beside it is newer.
  c = Recon({"compare", a, a, "--fail-on", "ate_increase>10%", "--json"});
  EXPECT_EQ(c.exit_code, 5) << c.err;
  EXPECT_NE(c.err.find("latest attempt failed"), std::string::npos) << c.err;
  const auto j = nlohmann::json::parse(c.out);
  EXPECT_EQ(j["fail_on"][0]["missing"], true);
  // Without rules the comparison still works, with a warning.
  c = Recon({"compare", a, a});
  EXPECT_EQ(c.exit_code, 0) << c.err;
  EXPECT_NE(c.err.find("a later attempt of this run failed"), std::string::npos) << c.err;

  // After a later success the same gate passes.
  ASSERT_EQ(Run({}).exit_code, 0);
  c = Recon({"compare", a, a, "--fail-on", "ate_increase>10%", "-q"});
  EXPECT_EQ(c.exit_code, 0) << c.err;
}

TEST_F(RunFolderTest, RunNamesThatWouldCollideWithTheLayoutAreRefused) {
  for (const char* bad : {"r.failed", "r.prev", ".hidden"}) {
    const CommandResult c = Recon({"run", DeskSession().string(), "--work", work().string(), "--name", bad});
    EXPECT_EQ(c.exit_code, 2) << bad << ": " << c.err;
    EXPECT_NE(c.err.find("--name"), std::string::npos) << c.err;
  }
  EXPECT_EQ(TreeDigest(run_dir()), run_before_);
}

}  // namespace
}  // namespace recon::test
