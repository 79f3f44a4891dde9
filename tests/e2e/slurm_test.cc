// `recon batch --engine slurm` on a real single-node Slurm (scripts/slurm-local: munged, slurmctld and
// slurmd from Debian, all state in the test's own folder and on its own ports). Each test starts its
// own cluster and stops it. Needs root and the slurm-wlm and munge packages (scripts/setup installs
// them with the test packages); label "slurm", and .ci/run checks that these tests ran.
#include <gtest/gtest.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <thread>

#include "tests/e2e/e2e_support.h"

namespace recon::test {
namespace {

namespace fs = std::filesystem;

// A one-node cluster for the test's lifetime; SLURM_CONF points the recon processes at it.
class LocalSlurm {
 public:
  explicit LocalSlurm(const fs::path& dir) : dir_(dir) {
    // Ports of its own (the pid spreads concurrent tests apart), so that a cluster another test or the
    // user started is left alone.
    const std::string port = std::to_string(20000 + 2 * (::getpid() % 10000));
    ::setenv("RECON_SLURM_DIR", dir.c_str(), 1);
    ::setenv("RECON_SLURM_PORT", port.c_str(), 1);
    start_ = RunCommand({(SourceDir() / "scripts" / "slurm-local").string(), "start"});
    ::setenv("SLURM_CONF", (dir / "slurm.conf").c_str(), 1);
  }
  ~LocalSlurm() {
    RunCommand({(SourceDir() / "scripts" / "slurm-local").string(), "stop"});
    ::unsetenv("SLURM_CONF");
  }
  bool up() const { return start_.exit_code == 0; }
  std::string why() const { return start_.err; }

 private:
  fs::path dir_;
  CommandResult start_;
};

// Skipped (not failed) for a user who is not root: the daemons need it. CI runs as root and checks
// that these tests ran.
#define START_SLURM(name, dir)                                                        \
  if (::geteuid() != 0) GTEST_SKIP() << "the local Slurm cluster needs root";         \
  LocalSlurm name(dir);                                                               \
  ASSERT_TRUE(name.up()) << "scripts/slurm-local start failed: " << name.why();

// Waits until squeue lists none of the jobs (at most `seconds`).
bool WaitForJobs(const std::string& jobs, int seconds) {
  for (int i = 0; i < seconds * 5; ++i) {
    const CommandResult q = RunCommand({"squeue", "-h", "-j", jobs});
    if (q.exit_code == 0 && q.out.empty()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
  }
  return false;
}

// The desk sample session copied to `to` (its parents created).
void CopyDesk(const fs::path& to) {
  fs::create_directories(to.parent_path());
  CopyTree(DeskSession(), to);
}

// A 90-frame synthetic session (room) and the desk sample under `root`.
void RoomAndDesk(const fs::path& root) {
  const CommandResult g = Recon({"synth", (root / "room").string(), "--frames", "90"});
  ASSERT_EQ(g.exit_code, 0) << g.err;
  CopyDesk(root / "rgbd_dataset_freiburg1_desk");
}

const nlohmann::json& SessionOf(const nlohmann::json& summary, const std::string& run) {
  for (const auto& s : summary["sessions"])
    if (s["run"] == run) return s;
  static const nlohmann::json none;
  ADD_FAILURE() << "no session " << run << " in " << summary.dump(1);
  return none;
}

TEST(SlurmBatchTest, OneArrayTaskPerSessionAndTheSummaryOfTheLocalBatch) {
  TempDir dir("recon-slurm");
  START_SLURM(slurm, dir / "cluster");
  const fs::path root = dir / "sessions";
  CopyDesk(root / "a" / "rgbd_dataset_freiburg1_desk");
  CopyDesk(root / "b" / "rgbd_dataset_freiburg1_desk");
  CopyDesk(root / "broken" / "rgbd_dataset_freiburg1_desk");
  fs::remove(root / "broken" / "rgbd_dataset_freiburg1_desk" / "depth.txt");

  const fs::path local = dir / "local", cluster = dir / "cluster_work";
  const CommandResult l = Recon({"batch", root.string(), "--work", local.string(), "--jobs", "2", "-q"});
  ASSERT_EQ(l.exit_code, 3) << l.err;
  const auto start = std::chrono::steady_clock::now();
  const CommandResult s = Recon({"batch", root.string(), "--work", cluster.string(), "--engine", "slurm",
                                 "--cpus-per-task", "1", "--max-running", "2", "--wait"});
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  EXPECT_EQ(s.exit_code, 3) << s.err;  // the broken session's exit code, as the local batch
  EXPECT_NE(s.err.find("submitted 3 session(s) as Slurm array job"), std::string::npos) << s.err;
  EXPECT_NE(s.err.find("squeue -j"), std::string::npos) << s.err;
  std::cerr << "slurm batch of 3 sessions: " << seconds << " s\n";

  const auto a = nlohmann::json::parse(ReadFileOrDie(local / "batch" / "summary.json"));
  const auto b = nlohmann::json::parse(ReadFileOrDie(cluster / "batch" / "summary.json"));
  EXPECT_EQ(b["exit_code"], 3);
  EXPECT_EQ(b["ok"], 2);
  EXPECT_EQ(b["failed"], 1);
  for (const auto& x : a["sessions"]) {
    const std::string run = x["run"];
    const auto& y = SessionOf(b, run);
    for (const char* key : {"status", "exit_code", "frames", "ate_rmse_m", "error", "log", "run_json"})
      EXPECT_EQ(x[key], y[key]) << run << " " << key;
    if (x["status"] == "ok") {
      for (const char* file : {"trajectory.txt", "mesh.glb"})
        EXPECT_EQ(ReadFileOrDie(local / "runs" / run / file), ReadFileOrDie(cluster / "runs" / run / file))
            << run << " " << file;
      EXPECT_TRUE(fs::exists(cluster / "runs" / run / "report.html")) << run;
    }
  }
  EXPECT_NE(SessionOf(b, "broken__rgbd_dataset_freiburg1_desk")["error"].get<std::string>().find("depth.txt"),
            std::string::npos);
  EXPECT_TRUE(fs::exists(cluster / "batch" / "index.html"));
  EXPECT_TRUE(fs::exists(cluster / "batch" / "summary.csv"));
  EXPECT_TRUE(fs::exists(cluster / "batch" / "logs" / "broken__rgbd_dataset_freiburg1_desk.log"));
}

// A task cancelled while its session runs: the summary (afterany) says which and why; the same command
// again completes it, from the cache, with the outputs of an uninterrupted run.
TEST(SlurmBatchTest, ACancelledTaskIsReportedAndResubmittingCompletesIt) {
  TempDir dir("recon-slurm");
  START_SLURM(slurm, dir / "cluster");
  const fs::path root = dir / "sessions";
  ASSERT_NO_FATAL_FAILURE(RoomAndDesk(root));
  const fs::path work = dir / "work";
  const std::vector<std::string> submit = {"batch", root.string(), "--work", work.string(), "--engine", "slurm",
                                           "--cpus-per-task", "1"};
  const CommandResult first = Recon(submit);
  ASSERT_EQ(first.exit_code, 0) << first.err;
  std::string array, summary_job;
  std::istringstream(first.out) >> array >> summary_job;
  ASSERT_FALSE(array.empty() || summary_job.empty()) << first.out;

  // The synthetic session (task 1, after "rgbd_..." in name order) once it has cached something.
  const fs::path room_log = work / "batch" / "logs" / "room.log";
  bool running = false;
  for (int i = 0; i < 600 && !running; ++i) {
    std::error_code ec;
    running = fs::exists(room_log, ec) && fs::file_size(room_log, ec) > 0;
    if (!running) std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  ASSERT_TRUE(running) << "the synthetic session's task did not start";
  ASSERT_EQ(RunCommand({"scancel", array + "_1"}).exit_code, 0);
  ASSERT_TRUE(WaitForJobs(array + "," + summary_job, 120));
  const auto cut = nlohmann::json::parse(ReadFileOrDie(work / "batch" / "summary.json"));
  const auto& room = SessionOf(cut, "room");
  EXPECT_EQ(room["status"], "failed") << cut.dump(1);
  EXPECT_NE(room["error"].get<std::string>().find("did not finish"), std::string::npos) << room["error"];
  EXPECT_EQ(SessionOf(cut, "rgbd_dataset_freiburg1_desk")["status"], "ok");
  EXPECT_NE(cut["exit_code"], 0);

  std::vector<std::string> again = submit;
  again.push_back("--wait");
  const CommandResult second = Recon(again);
  ASSERT_EQ(second.exit_code, 0) << second.err;
  const auto done = nlohmann::json::parse(ReadFileOrDie(work / "batch" / "summary.json"));
  EXPECT_EQ(done["ok"], 2) << done.dump(1);
  // Resumed: the desk session's run is all cache hits.
  const auto desk = RunJson(work, "rgbd_dataset_freiburg1_desk");
  for (const auto& s : desk["stages"]) EXPECT_EQ(s["computed"], 0) << s["name"];

  const fs::path alone = dir / "alone";
  ASSERT_EQ(Recon({"run", (root / "room").string(), "--work", alone.string(), "--name", "room", "-q"}).exit_code, 0);
  for (const char* file : {"trajectory.txt", "mesh.glb", "map.bt"})
    EXPECT_EQ(ReadFileOrDie(alone / "runs" / "room" / file), ReadFileOrDie(work / "runs" / "room" / file)) << file;
}

// A session longer than --shard-frames: three shard tasks fill the cache with its per-frame work, the
// session task after them computes none of it, and the outputs are those of a local run. A short
// session beside it is not sharded.
TEST(SlurmBatchTest, ALongSessionInThreeShardsMatchesALocalRun) {
  TempDir dir("recon-slurm");
  START_SLURM(slurm, dir / "cluster");
  const fs::path root = dir / "sessions";
  ASSERT_NO_FATAL_FAILURE(RoomAndDesk(root));
  const fs::path work = dir / "work", local = dir / "local";
  const auto start = std::chrono::steady_clock::now();
  const CommandResult s = Recon({"batch", root.string(), "--work", work.string(), "--engine", "slurm",
                                 "--cpus-per-task", "1", "--shard-frames", "30", "--wait"});
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  ASSERT_EQ(s.exit_code, 0) << s.err;
  EXPECT_NE(s.err.find("room: 90 frames in 3 shard(s) of 30"), std::string::npos) << s.err;
  EXPECT_NE(s.err.find("submitted 3 shard task(s)"), std::string::npos) << s.err;
  std::cerr << "slurm batch with a session in 3 shards: " << seconds << " s\n";
  for (const char* shard : {"room.frames-0-30", "room.frames-30-60", "room.frames-60-90"}) {
    const auto j = RunJson(work, shard);
    EXPECT_EQ(j["status"], "ok") << shard;
    EXPECT_EQ(StageOf(j, "decode")["computed"], 30) << shard;
  }
  EXPECT_FALSE(fs::exists(work / "runs" / "rgbd_dataset_freiburg1_desk.frames-0-30"));
  const auto room = RunJson(work, "room");
  for (const char* stage : {"decode", "depth_filter", "features", "features_3d"})
    EXPECT_EQ(StageOf(room, stage)["computed"], 0) << stage;

  ASSERT_EQ(Recon({"batch", root.string(), "--work", local.string(), "-q"}).exit_code, 0);
  for (const char* run : {"room", "rgbd_dataset_freiburg1_desk"})
    for (const char* file : {"trajectory.txt", "edges.json", "loops.json", "mesh.glb", "map.bt"})
      EXPECT_EQ(ReadFileOrDie(local / "runs" / run / file), ReadFileOrDie(work / "runs" / run / file))
          << run << " " << file;
}

TEST(SlurmBatchTest, DryRunPrintsTheScriptsAndSubmitsNothing) {
  TempDir dir("recon-slurm");
  const fs::path root = dir / "sessions";
  CopyDesk(root / "rgbd_dataset_freiburg1_desk");
  const fs::path work = dir / "work";
  const CommandResult r = Recon({"batch", root.string(), "--work", work.string(), "--engine", "slurm", "--dry-run",
                                 "--partition", "gpu", "--time", "1:00:00", "--mem", "4G", "--cpus-per-task", "4",
                                 "--max-running", "3", "--sbatch-arg=--account=lab"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  for (const char* text : {"#SBATCH --partition=gpu", "#SBATCH --time=1:00:00", "#SBATCH --mem=4G",
                           "#SBATCH --cpus-per-task=4", "--slurm-task", "--slurm-summary",
                           "sbatch --parsable --array=0-0%3 --account=lab",
                           "--dependency=afterany:ARRAY_JOB_ID --account=lab"})
    EXPECT_NE(r.out.find(text), std::string::npos) << text << "\n" << r.out;
  EXPECT_FALSE(fs::exists(work)) << "a dry run writes nothing";
  // Sharding a session longer than --shard-frames: a shard array the session array depends on.
  const CommandResult sharded = Recon({"batch", root.string(), "--work", work.string(), "--engine", "slurm",
                                       "--dry-run", "--shard-frames", "4"});
  ASSERT_EQ(sharded.exit_code, 0) << sharded.err;
  for (const char* text : {"--slurm-shard", "sbatch --parsable --array=0-2 ", "--dependency=afterany:SHARD_JOB_ID"})
    EXPECT_NE(sharded.out.find(text), std::string::npos) << text << "\n" << sharded.out;
  EXPECT_FALSE(fs::exists(work));
  const CommandResult local = Recon({"batch", root.string(), "--work", work.string(), "--shard-frames", "4"});
  EXPECT_EQ(local.exit_code, 2);
  EXPECT_NE(local.err.find("--shard-frames shards sessions across Slurm tasks"), std::string::npos) << local.err;
  // Flags that cannot work fail before anything is written.
  const CommandResult bad =
      Recon({"batch", root.string(), "--work", work.string(), "--engine", "slurm", "--cpus-per-task", "0"});
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_NE(bad.err.find("--cpus-per-task must be at least 1"), std::string::npos) << bad.err;
  EXPECT_FALSE(fs::exists(work));
}

TEST(SlurmBatchTest, NoSbatchIsAnIoErrorSayingWhatToInstall) {
  TempDir dir("recon-slurm");
  const fs::path root = dir / "sessions";
  CopyDesk(root / "rgbd_dataset_freiburg1_desk");
  const char* old_path = std::getenv("PATH");
  const std::string saved = old_path ? old_path : "";
  ::setenv("PATH", (dir / "empty").c_str(), 1);
  const CommandResult r =
      Recon({"batch", root.string(), "--work", (dir / "work").string(), "--engine", "slurm"});
  ::setenv("PATH", saved.c_str(), 1);
  EXPECT_EQ(r.exit_code, 4) << r.err;
  EXPECT_NE(r.err.find("sbatch: not found on PATH"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace recon::test
