// The recon command line: help, version, eval errors, inspect (eval against the independent
// evaluator is in shared_data_test.cc).
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <random>

#include "pipeline/core/trajectory_io.h"
#include "tests/e2e/e2e_support.h"

namespace recon::test {
namespace {

TEST(CliTest, VersionAndHelpOnEverySubcommand) {
  const CommandResult v = Recon({"--version"});
  EXPECT_EQ(v.exit_code, 0);
  EXPECT_NE(v.out.find("recon 0."), std::string::npos) << v.out;
  for (const char* sub : {"run", "eval", "synth", "inspect"}) {
    const CommandResult h = Recon({sub, "--help"});
    EXPECT_EQ(h.exit_code, 0) << sub;
    EXPECT_NE(h.out.find("Usage"), std::string::npos) << sub << ": " << h.out;
  }
  const CommandResult run_help = Recon({"run", "--help"});
  for (const char* flag : {"--config", "--work", "--set", "--until", "--force", "--threads", "--name"})
    EXPECT_NE(run_help.out.find(flag), std::string::npos) << flag;
  EXPECT_EQ(Recon({}).exit_code, 2) << "no subcommand is a usage error";
}

TEST(CliTest, EvalErrorsNameTheFile) {
  TempDir dir;
  std::ofstream(dir / "bad.txt") << "1 2 3\n";
  const CommandResult r = Recon({"eval", (DeskSession() / "groundtruth.txt").string(), (dir / "bad.txt").string()});
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_NE(r.err.find("bad.txt:1"), std::string::npos) << r.err;
  EXPECT_EQ(Recon({"eval", (dir / "none.txt").string(), (dir / "bad.txt").string()}).exit_code, 3);
}

// cloud.backend 'pcl' is a shared library loaded beside the binary on first use (the binary does not
// link PCL): it runs from the build tree, and a binary without the library beside it fails with
// exit code 4 naming the library, after the stages before the features have been cached.
TEST(CliTest, PclBackendLoadsBesideTheBinary) {
  TempDir dir;
  const std::vector<std::string> args = {"run", DeskSession().string(), "--work", (dir / "work").string(), "-q",
                                         "--set", "cloud.backend=pcl", "--until", "features_3d"};
  const CommandResult ok = Recon(args);
  ASSERT_EQ(ok.exit_code, 0) << ok.err;
  const nlohmann::json cloud = StageOf(RunJson(dir / "work", "rgbd_dataset_freiburg1_desk_9frames"), "features_3d");
  EXPECT_EQ(cloud.at("computed").get<int>(), 9) << cloud.dump();

  std::filesystem::copy_file(ReconBinary(), dir / "recon");
  std::vector<std::string> alone = {(dir / "recon").string()};
  alone.insert(alone.end(), args.begin(), args.end());
  alone[4] = (dir / "work2").string();
  const CommandResult missing = RunCommand(alone);
  EXPECT_EQ(missing.exit_code, 4) << missing.err;
  EXPECT_NE(missing.err.find((dir / "librecon_pcl.so").string()), std::string::npos) << missing.err;
  size_t decoded = 0;  // what was computed before the failure stays cached
  for (const auto& e : std::filesystem::recursive_directory_iterator(dir / "work2" / "cache" / "decode"))
    decoded += e.path().filename() == "manifest.json";
  EXPECT_EQ(decoded, 9u);
}

TEST(CliTest, InspectShowsCacheAndRuns) {
  TempDir work;
  ASSERT_EQ(Recon({"run", DeskSession().string(), "--work", work.path().string(), "-q"}).exit_code, 0);
  const CommandResult text = Recon({"inspect", work.path().string()});
  ASSERT_EQ(text.exit_code, 0) << text.err;
  EXPECT_NE(text.out.find("decode"), std::string::npos) << text.out;
  EXPECT_NE(text.out.find("rgbd_dataset_freiburg1_desk_9frames"), std::string::npos) << text.out;
  const CommandResult json = Recon({"inspect", work.path().string(), "--json"});
  ASSERT_EQ(json.exit_code, 0);
  const auto j = nlohmann::json::parse(json.out);
  EXPECT_EQ(j["cache"]["decode"]["entries"], 9);
  EXPECT_EQ(j["cache"]["depth_filter"]["entries"], 9);
  ASSERT_EQ(j["runs"].size(), 1u);
  EXPECT_EQ(j["runs"][0]["status"], "ok");
  EXPECT_EQ(Recon({"inspect", (work.path() / "nope").string()}).exit_code, 3);
}

TEST(CliTest, PrintConfigShowsEffectiveValues) {
  const CommandResult r = Recon({"run", "--print-config", "--set", "depth_filter.kernel=9"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("kernel: 9"), std::string::npos) << r.out;
}

}  // namespace
}  // namespace recon::test
