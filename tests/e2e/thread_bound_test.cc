// `--threads N` bounds every thread of a run (the run context's arena, TBB loops a stage runs on its
// own, OpenCV's loops), and Slurm's allocation is the default. Checked from outside: the recon process's
// threads are sampled from /proc/PID/task while the run computes, from the moment its cache folder
// exists until its run folder is published. TBB and OpenCV keep their worker threads alive once
// started, so a pool larger than the bound shows in the samples even when its work was short. Outside
// that window two threads do no work and are not counted: OpenBLAS starts one when the library loads,
// which ends when main() makes BLAS single-threaded, and TBB starts its thread server when the run's
// bound is lifted at the end.
#include <gtest/gtest.h>

#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <fstream>
#include <optional>
#include <set>
#include <string>
#include <thread>

#include "tests/e2e/e2e_support.h"

namespace recon::test {
namespace {

namespace fs = std::filesystem;

struct ThreadWatch {
  size_t max_threads = 0;       // the most threads seen at once
  std::set<std::string> names;  // every thread name seen (/proc/PID/task/TID/comm), for messages
  int exit_code = -1;
  std::string Names() const {
    std::string out;
    for (const std::string& n : names) out += (out.empty() ? "" : ", ") + n;
    return out;
  }
};

// Runs `recon run` (args) with --work `work` and samples its threads every half millisecond while
// the run computes (see the top), until it exits.
ThreadWatch WatchThreads(const std::vector<std::string>& args, const fs::path& work) {
  const pid_t pid = SpawnQuiet(args);
  const fs::path tasks = fs::path("/proc") / std::to_string(pid) / "task";
  ThreadWatch w;
  for (;;) {
    int status = 0;
    if (::waitpid(pid, &status, WNOHANG) == pid) {
      w.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
      return w;
    }
    std::error_code ec;
    if (!fs::exists(work / "cache", ec) || fs::exists(work / "runs" / "desk" / "run.json", ec)) {
      ::usleep(200);
      continue;
    }
    size_t n = 0;
    for (fs::directory_iterator it(tasks, ec); !ec && it != fs::directory_iterator(); it.increment(ec)) {
      ++n;
      std::ifstream comm(it->path() / "comm");
      std::string name;
      if (std::getline(comm, name)) w.names.insert(name);
    }
    // A sample the publish overtook may hold the thread TBB starts after it: not counted.
    if (!fs::exists(work / "runs" / "desk" / "run.json", ec)) w.max_threads = std::max(w.max_threads, n);
    ::usleep(500);
  }
}

std::vector<std::string> RunArgs(const fs::path& work, std::vector<std::string> extra) {
  std::vector<std::string> args = {ReconBinary().string(), "run", DeskSession().string(), "--work", work.string(),
                                   "--name", "desk", "-q"};
  args.insert(args.end(), extra.begin(), extra.end());
  return args;
}

// Sets an environment variable for the scope (the recon processes started meanwhile inherit it).
class ScopedEnv {
 public:
  ScopedEnv(const char* name, const char* value) : name_(name) {
    if (const char* old = std::getenv(name)) old_ = old;
    ::setenv(name, value, 1);
  }
  ~ScopedEnv() {
    if (old_) ::setenv(name_, old_->c_str(), 1);
    else ::unsetenv(name_);
  }

 private:
  const char* name_;
  std::optional<std::string> old_;
};

TEST(ThreadBoundTest, ARunWithOneThreadNeverHasASecondThread) {
  TempDir work("recon-threads");
  const ThreadWatch w = WatchThreads(RunArgs(work.path(), {"--threads", "1"}), work.path());
  ASSERT_EQ(w.exit_code, 0);
  EXPECT_EQ(w.max_threads, 1u) << "threads seen: " << w.Names();
  EXPECT_EQ(RunJson(work.path(), "desk")["threads"], 1);
}

// The sampling does see worker threads: with two allowed, the second one appears (the check above
// could not pass only because the samples missed them), and no more than two.
TEST(ThreadBoundTest, ARunWithTwoThreadsHasTwo) {
  TempDir work("recon-threads");
  const ThreadWatch w = WatchThreads(RunArgs(work.path(), {"--threads", "2"}), work.path());
  ASSERT_EQ(w.exit_code, 0);
  EXPECT_EQ(w.max_threads, 2u) << "threads seen: " << w.Names();
}

TEST(ThreadBoundTest, SlurmCpusPerTaskIsTheDefaultAndTheFlagWins) {
  ScopedEnv slurm("SLURM_CPUS_PER_TASK", "1");
  {
    TempDir work("recon-threads");
    const ThreadWatch w = WatchThreads(RunArgs(work.path(), {}), work.path());
    ASSERT_EQ(w.exit_code, 0);
    EXPECT_EQ(w.max_threads, 1u) << "threads seen: " << w.Names();
    EXPECT_EQ(RunJson(work.path(), "desk")["threads"], 1);
  }
  {
    TempDir work("recon-threads");
    ASSERT_EQ(Recon({"run", DeskSession().string(), "--work", work.path().string(), "--name", "desk", "-q",
                     "--threads", "3"})
                  .exit_code,
              0);
    EXPECT_EQ(RunJson(work.path(), "desk")["threads"], 3);
  }
}

TEST(ThreadBoundTest, AnUnusableSlurmCpusPerTaskFallsBackToOnePerCore) {
  const int cores = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  for (const char* value : {"", "0", "two", "2(x3)"}) {
    ScopedEnv slurm("SLURM_CPUS_PER_TASK", value);
    TempDir work("recon-threads");
    ASSERT_EQ(Recon({"run", DeskSession().string(), "--work", work.path().string(), "--name", "desk", "-q",
                     "--until", "decode"})
                  .exit_code,
              0);
    EXPECT_EQ(RunJson(work.path(), "desk")["threads"], cores) << "SLURM_CPUS_PER_TASK='" << value << "'";
  }
}

}  // namespace
}  // namespace recon::test
