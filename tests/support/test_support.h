// Helpers shared by the test suites: temporary directories, paths to the sources and the binary.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

namespace recon::test {

// A fresh directory under the system temp dir, removed when the object goes out of scope
// (kept when RECON_KEEP_TEST_DIRS is set, for debugging).
class TempDir {
 public:
  explicit TempDir(const std::string& tag = "recon-test");
  ~TempDir();
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const std::filesystem::path& path() const { return path_; }
  std::filesystem::path operator/(const std::string& name) const { return path_ / name; }

 private:
  std::filesystem::path path_;
};

// The repository root (the environment's RECON_SOURCE_DIR, else the one the tests were built from).
std::filesystem::path SourceDir();
// The shared folder beside the repository (RECON_SHARED_DIR overrides the configured one). Only
// tests registered with recon_add_shared_test (label "shared") may read it: a clone on its own
// has none.
std::filesystem::path SharedDir();
// SharedDir()/data: the real TUM subsets, fr3/teddy among them.
std::filesystem::path SharedDataDir();
// SharedDir()/tools/trajeval.py, the independent evaluator `recon eval` must agree with.
std::filesystem::path TrajevalScript();
// The repository's sample_data/ (fr1/desk 9 frames, fr3/cabinet keyframes): any test may read it.
std::filesystem::path SampleDataDir();
// The `recon` executable built with the tests (RECON_BINARY overrides).
std::filesystem::path ReconBinary();

// Result of running a command: exit status and what it printed.
struct CommandResult {
  int exit_code = -1;
  std::string out;  // stdout
  std::string err;  // stderr
};
// Runs `args` (no shell) with the given working directory; captures stdout and stderr.
CommandResult RunCommand(const std::vector<std::string>& args, const std::filesystem::path& cwd = {});

// Reads a whole file (fails the test when it cannot).
std::string ReadFileOrDie(const std::filesystem::path& path);

}  // namespace recon::test
