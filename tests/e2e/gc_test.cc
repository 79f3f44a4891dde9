// `recon gc` on real runs: what it removes (only entries no kept run references), what it never
// removes (what a running process uses), and that nothing it leaves is damaged.
#include <fcntl.h>
#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <chrono>
#include <fstream>
#include <set>
#include <sstream>
#include <thread>

#include "pipeline/core/fs.h"
#include "tests/e2e/e2e_support.h"

namespace recon::test {
namespace {

namespace fs = std::filesystem;

// Every complete entry in a cache, as "stage/key".
std::set<std::string> Entries(const fs::path& cache) {
  std::set<std::string> out;
  for (const auto& stage : fs::directory_iterator(cache)) {
    const std::string s = stage.path().filename().string();
    if (s.front() == '.') continue;
    for (const auto& prefix : fs::directory_iterator(stage.path())) {
      if (prefix.path().filename().string().size() != 2) continue;
      for (const auto& e : fs::directory_iterator(prefix.path()))
        if (fs::exists(e.path() / "manifest.json")) out.insert(s + "/" + e.path().filename().string());
    }
  }
  return out;
}

std::set<std::string> RunEntries(const nlohmann::json& run) {
  std::set<std::string> out;
  for (const auto& s : run["stages"])
    for (const auto& k : s["keys"]) out.insert(s["name"].get<std::string>() + "/" + k.get<std::string>());
  return out;
}

// Moves a path's modification time `days` into the past.
void Age(const fs::path& p, double days) {
  const auto t = fs::last_write_time(p) - std::chrono::duration_cast<fs::file_time_type::duration>(
                                              std::chrono::duration<double>(days * 86400.0));
  fs::last_write_time(p, t);
}

class GcTest : public ::testing::Test {
 protected:
  void SetUp() override {
    session_ = SampleDataDir() / "rgbd_dataset_freiburg1_desk_9frames";
    ASSERT_EQ(Run("a").exit_code, 0);
    // b differs from a from depth_filter on: both share their decode entries only.
    ASSERT_EQ(Run("b", {"--set", "depth_filter.kernel=3"}).exit_code, 0);
  }
  CommandResult Run(const std::string& name, std::vector<std::string> extra = {}) {
    std::vector<std::string> args = {"run", session_.string(), "--work", work_.path().string(), "--name", name, "-q"};
    args.insert(args.end(), extra.begin(), extra.end());
    const CommandResult r = Recon(args);
    EXPECT_EQ(r.exit_code, 0) << r.err;
    return r;
  }
  CommandResult Gc(std::vector<std::string> extra) {
    std::vector<std::string> args = {"gc", work_.path().string()};
    args.insert(args.end(), extra.begin(), extra.end());
    return Recon(args);
  }
  fs::path cache() const { return work_.path() / "cache"; }

  TempDir work_{"recon-gc"};
  fs::path session_;
};

TEST_F(GcTest, KeepsEveryRunByDefaultAndDryRunRemovesNothing) {
  const auto before = TreeDigest(cache());
  const CommandResult r = Gc({});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(TreeDigest(cache()), before);
  const CommandResult d = Gc({"--keep-runs", "b", "--dry-run", "--json"});
  ASSERT_EQ(d.exit_code, 0) << d.err;
  EXPECT_EQ(TreeDigest(cache()), before) << "--dry-run must not remove anything";
  const auto report = nlohmann::json::parse(d.out);
  EXPECT_TRUE(report["dry_run"].get<bool>());
  size_t would = 0;
  for (const auto& [stage, s] : report["stages"].items()) would += s["removed"].get<size_t>();
  const auto a = RunEntries(RunJson(work_.path(), "a")), b = RunEntries(RunJson(work_.path(), "b"));
  size_t only_a = 0;
  for (const std::string& e : a) only_a += !b.count(e);
  EXPECT_EQ(would, only_a);
  EXPECT_GT(only_a, 0u);
}

TEST_F(GcTest, RemovesExactlyWhatNoKeptRunReferences) {
  const auto a = RunEntries(RunJson(work_.path(), "a")), b = RunEntries(RunJson(work_.path(), "b"));
  ASSERT_EQ(Entries(cache()).size(), [&] {
    std::set<std::string> all = a;
    all.insert(b.begin(), b.end());
    return all.size();
  }());
  const CommandResult r = Gc({"--keep-runs", "b"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(Entries(cache()), b);
  EXPECT_NE(r.out.find("not kept: a"), std::string::npos) << r.out;
  // b is whole: a re-run finds every entry, none damaged.
  Run("b", {"--set", "depth_filter.kernel=3"});
  const auto again = RunJson(work_.path(), "b");
  EXPECT_EQ(again["damaged_entries"], 0);
  for (const auto& s : again["stages"]) EXPECT_EQ(s["computed"], 0) << s["name"];
  // a's own entries were removed and come back as they were.
  Run("a");
  EXPECT_EQ(
      Entries(cache()).size(), a.size() + b.size() - [&] {
        size_t shared = 0;
        for (const std::string& e : a) shared += b.count(e);
        return shared;
      }());
  EXPECT_EQ(RunJson(work_.path(), "a")["damaged_entries"], 0);
}

TEST_F(GcTest, OlderThanDropsOldRunsAndMaxSizeRemovesLeastRecentlyUsedFirst) {
  const auto a = RunEntries(RunJson(work_.path(), "a")), b = RunEntries(RunJson(work_.path(), "b"));
  // a finished 30 days ago and its entries were last used then.
  Age(work_.path() / "runs" / "a" / "run.json", 30);
  for (const std::string& e : a)
    if (!b.count(e)) {
      const auto slash = e.find('/');
      const std::string stage = e.substr(0, slash), key = e.substr(slash + 1);
      Age(cache() / stage / key.substr(0, 2) / key, 30);
    }
  const CommandResult r = Gc({"--older-than", "7"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(Entries(cache()), b);

  // Both runs gone: of b's entries, the oldest go first until the cache fits.
  fs::remove_all(work_.path() / "runs" / "b");
  const auto entries = Entries(cache());
  std::vector<std::string> order(entries.begin(), entries.end());
  for (size_t i = 0; i < order.size(); ++i) {
    const std::string& e = order[i];
    const auto slash = e.find('/');
    const std::string stage = e.substr(0, slash), key = e.substr(slash + 1);
    Age(cache() / stage / key.substr(0, 2) / key, 10.0 + static_cast<double>(i));  // order[last] oldest
  }
  const CommandResult dry = Gc({"--older-than", "0", "--json", "--dry-run"});
  ASSERT_EQ(dry.exit_code, 0) << dry.err;
  const uint64_t total = nlohmann::json::parse(dry.out)["bytes_before"];
  const uint64_t limit = total / 2;
  const CommandResult m = Gc({"--older-than", "0", "--max-size", std::to_string(limit), "--json"});
  ASSERT_EQ(m.exit_code, 0) << m.err;
  const auto report = nlohmann::json::parse(m.out);
  EXPECT_LE(report["bytes_after"].get<uint64_t>(), limit);
  const auto left = Entries(cache());
  ASSERT_FALSE(left.empty());
  ASSERT_LT(left.size(), order.size());
  // What is left is a prefix of `order` (the most recently used).
  for (size_t i = 0; i < order.size(); ++i) EXPECT_EQ(left.count(order[i]) > 0, i < left.size()) << order[i];
}

TEST_F(GcTest, UnreadableManifestOrUnknownRunRemovesNothing) {
  const auto before = TreeDigest(cache());
  const CommandResult u = Gc({"--keep-runs", "c"});
  EXPECT_EQ(u.exit_code, 2) << u.err;
  EXPECT_NE(u.err.find("--keep-runs c: no run of that name"), std::string::npos) << u.err;
  {
    std::ofstream f(work_.path() / "runs" / "a" / "run.json", std::ios::trunc);
    f << "{\"stages\": [";
  }
  const CommandResult r = Gc({"--keep-runs", "b"});
  EXPECT_EQ(r.exit_code, 3) << r.err;
  EXPECT_NE(r.err.find("runs/a/run.json"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("removes nothing"), std::string::npos) << r.err;
  EXPECT_EQ(TreeDigest(cache()), before);
  EXPECT_EQ(Gc({"--max-size", "12 parsecs"}).exit_code, 2);
}

// The pins in the one live lease of a cache (a run in progress).
std::set<std::string> LeasePins(const fs::path& cache) {
  std::set<std::string> out;
  for (const auto& e : fs::directory_iterator(cache / ".leases")) {
    if (e.path().extension() != ".lease") continue;
    std::ifstream f(e.path());
    for (std::string line; std::getline(f, line);) out.insert(line);
  }
  return out;
}

TEST(GcWhileRunningTest, NeverRemovesWhatARunningProcessUses) {
  TempDir root("recon-gc-live");
  const fs::path session = root.path() / "synthetic", work = root.path() / "work";
  ASSERT_EQ(
      Recon({"synth", session.string(), "--frames", "40", "--seed", "5", "--set", "synth.lap_duration=12"}).exit_code,
      0);
  const auto run = [&](const std::string& name, const fs::path& w, std::vector<std::string> extra) {
    std::vector<std::string> args = {
        ReconBinary().string(), "run", session.string(), "--work", w.string(), "--name", name, "-q", "--threads", "1"};
    args.insert(args.end(), extra.begin(), extra.end());
    return args;
  };
  const std::vector<std::string> changed = {"--set", "registration.refine_iterations=7"};
  ASSERT_EQ(RunCommand(run("old", work, {})).exit_code, 0);
  const auto old_entries = RunEntries(RunJson(work, "old"));

  // A second run reuses old's decode and feature entries and computes its own registrations;
  // stopped (SIGSTOP) once it has pinned some of those, it holds its lease while gc runs.
  const pid_t pid = SpawnQuiet(run("new", work, changed));
  std::set<std::string> pins;
  for (int i = 0; i < 6000; ++i) {  // up to 60 s
    if (fs::exists(work / "cache" / ".leases")) {
      ::kill(pid, SIGSTOP);
      pins = LeasePins(work / "cache");
      bool registering = false;
      for (const std::string& p : pins) registering = registering || p.rfind("registration/", 0) == 0;
      if (registering) break;
      ::kill(pid, SIGCONT);
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_FALSE(pins.empty()) << "the run never pinned a registration entry";
  // Drop every run: only the live run's pins protect anything now.
  fs::remove_all(work / "runs" / "old");
  const CommandResult g = Recon({"gc", work.string(), "--older-than", "0", "--json"});
  ::kill(pid, SIGCONT);
  ASSERT_EQ(g.exit_code, 0) << g.err;
  const auto report = nlohmann::json::parse(g.out);
  EXPECT_EQ(report["live_leases"], 1);
  size_t removed = 0;
  for (const auto& [stage, s] : report["stages"].items()) removed += s["removed"].get<size_t>();
  EXPECT_GT(removed, 0u) << "old's registration and later entries were not in use and should go";
  const auto left = Entries(work / "cache");
  size_t shared_pins = 0;
  for (const std::string& p : pins)
    if (old_entries.count(p)) {
      ++shared_pins;
      EXPECT_TRUE(left.count(p)) << p << " was in use and was removed";
    }
  EXPECT_GT(shared_pins, 0u) << "the run used none of old's entries: the test tests nothing";

  int status = 0;
  ASSERT_EQ(::waitpid(pid, &status, 0), pid);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0);
  const auto result = RunJson(work, "new");
  EXPECT_EQ(result["damaged_entries"], 0);
  // The interrupted run's results are those of a run that never met gc.
  ASSERT_EQ(RunCommand(run("new", root.path() / "solo", changed)).exit_code, 0);
  const auto solo = RunJson(root.path() / "solo", "new");
  for (const auto& s : solo["stages"]) EXPECT_EQ(StageOf(result, s["name"])["digest"], s["digest"]) << s["name"];
  EXPECT_TRUE(LeasePins(work / "cache").empty()) << "an ended run leaves no lease";
}

}  // namespace
}  // namespace recon::test
