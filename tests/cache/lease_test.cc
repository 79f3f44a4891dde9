// Leases (pipeline/cache/lease.h): a live process's pins are seen by the collector, an ended
// process's lease is recognised by its free lock and removed, whatever way the process ended.
#include "pipeline/cache/lease.h"

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <set>

#include "pipeline/cache/cache.h"
#include "tests/support/test_support.h"

namespace recon {
namespace {

namespace fs = std::filesystem;

Digest KeyOf(const std::string& text) {
  KeyBuilder b("stage", 1);
  b.Value("v", text);
  return b.Finish();
}

// A child process that looks up one entry, tells the parent, and waits to be told to exit.
struct Child {
  pid_t pid = -1;
  int to_child = -1, from_child = -1;
  Child(const fs::path& root, const Digest& key) {
    int down[2], up[2];
    EXPECT_EQ(::pipe(down), 0);
    EXPECT_EQ(::pipe(up), 0);
    pid = ::fork();
    if (pid == 0) {
      ::close(down[1]);
      ::close(up[0]);
      {
        Cache cache(root, nullptr);
        cache.Lookup("stage", key);  // absent: still pinned, before it is looked for
        char c = 1;
        if (::write(up[1], &c, 1) != 1) ::_exit(2);
        if (::read(down[0], &c, 1) != 1) ::_exit(3);  // parent gone: exit as well
      }
      ::_exit(0);
    }
    ::close(down[0]);
    ::close(up[1]);
    to_child = down[1];
    from_child = up[0];
    char c;
    EXPECT_EQ(::read(from_child, &c, 1), 1);
  }
  int Finish() {
    char c = 1;
    EXPECT_EQ(::write(to_child, &c, 1), 1);
    int status = 0;
    ::waitpid(pid, &status, 0);
    ::close(to_child);
    ::close(from_child);
    return status;
  }
  void Kill() {
    ::kill(pid, SIGKILL);
    int status = 0;
    ::waitpid(pid, &status, 0);
    ::close(to_child);
    ::close(from_child);
  }
};

size_t LeaseFiles(const fs::path& root) {
  size_t n = 0;
  for (const auto& e : fs::directory_iterator(root / kLeaseDir)) n += e.path().extension() == ".lease";
  return n;
}

TEST(LeaseTest, LiveProcessPinsAreSeenAndAnEndedOnesLeaseGoes) {
  test::TempDir dir("recon-lease");
  const Digest key = KeyOf("one");
  Child child(dir.path(), key);
  {
    const ExclusiveLeaseLock lock(dir.path());
    const LeaseScan scan = lock.Scan();
    EXPECT_EQ(scan.live, 1);
    EXPECT_EQ(scan.dead_removed, 0);
    EXPECT_EQ(scan.pinned.count("stage/" + key.Hex()), 1u);
  }
  EXPECT_EQ(child.Finish(), 0);
  EXPECT_EQ(LeaseFiles(dir.path()), 0u) << "a Cache removes its lease when it ends";
}

TEST(LeaseTest, KilledProcessLeaseIsRemovedByTheSweepAndByTheCollector) {
  test::TempDir dir("recon-lease");
  for (int round = 0; round < 2; ++round) {
    Child child(dir.path(), KeyOf("two"));
    child.Kill();
    ASSERT_EQ(LeaseFiles(dir.path()), 1u) << "SIGKILL leaves the file behind";
    if (round == 0) {
      const Cache cache(dir.path(), nullptr);
      EXPECT_EQ(cache.SweepStaleTemporaries(), 1);
    } else {
      const ExclusiveLeaseLock lock(dir.path());
      const LeaseScan scan = lock.Scan();
      EXPECT_EQ(scan.live, 0);
      EXPECT_EQ(scan.dead_removed, 1);
      EXPECT_TRUE(scan.pinned.empty());
    }
    EXPECT_EQ(LeaseFiles(dir.path()), 0u);
  }
}

TEST(LeaseTest, EachEntryIsPinnedOnceAndWritersPinToo) {
  test::TempDir dir("recon-lease");
  Cache cache(dir.path(), nullptr);
  const Digest a = KeyOf("a"), b = KeyOf("b");
  cache.Lookup("stage", a);
  cache.Lookup("stage", a);
  auto w = cache.Create("other", StageKey{b, nlohmann::json::object()}, 1);
  const ExclusiveLeaseLock lock(dir.path());  // our own lease counts as live: flock is per open file
  const LeaseScan scan = lock.Scan();
  EXPECT_EQ(scan.live, 1);
  EXPECT_EQ(scan.pinned, (std::set<std::string>{"stage/" + a.Hex(), "other/" + b.Hex()}));
  std::string text;
  for (const auto& e : fs::directory_iterator(dir.path() / kLeaseDir))
    if (e.path().extension() == ".lease") text = test::ReadFileOrDie(e.path());
  EXPECT_EQ(std::count(text.begin(), text.end(), '\n'), 2) << text;
}

}  // namespace
}  // namespace recon
