// The recon command line: help, version, eval against the independent evaluator, inspect.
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

TEST(CliTest, EvalAgreesWithTheIndependentEvaluator) {
  TempDir dir;
  // Ground truth: the real fr1/desk trajectory; estimate: every third pose, rigidly moved, with
  // noise and a little time jitter.
  const auto gt = ReadTumTrajectory(DeskSession() / "groundtruth.txt");
  std::mt19937 rng(7);
  std::normal_distribution<double> noise(0.0, 0.01);
  std::uniform_real_distribution<double> jitter(-0.004, 0.004);
  Eigen::Isometry3d offset = Eigen::Isometry3d::Identity();
  offset.linear() = Eigen::AngleAxisd(0.3, Eigen::Vector3d(0.2, 1, 0.1).normalized()).toRotationMatrix();
  offset.translation() = Eigen::Vector3d(0.5, -1, 2);
  std::vector<StampedPose> est;
  for (size_t i = 0; i < gt.size(); i += 3) {
    StampedPose p = gt[i];
    p.t += jitter(rng);
    p.world_from_cam = offset * p.world_from_cam;
    p.world_from_cam.translation() += Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
    p.world_from_cam.rotate(Eigen::AngleAxisd(noise(rng), Eigen::Vector3d::UnitZ()));
    est.push_back(p);
  }
  std::ofstream(dir / "est.txt") << FormatTumTrajectory(est);
  const std::string gt_file = (DeskSession() / "groundtruth.txt").string();
  const std::string trajeval = (SourceDir().parent_path() / "shared" / "tools" / "trajeval.py").string();
  for (const std::vector<std::string>& extra : {std::vector<std::string>{}, {"--sim3"}, {"--rpe-delta", "0.5"}}) {
    std::vector<std::string> ours = {"eval", gt_file, (dir / "est.txt").string(), "--json"};
    std::vector<std::string> ref = {"/usr/bin/python3", trajeval, gt_file, (dir / "est.txt").string(), "--json"};
    ours.insert(ours.end(), extra.begin(), extra.end());
    ref.insert(ref.end(), extra.begin(), extra.end());
    const CommandResult a = Recon(ours);
    const CommandResult b = RunCommand(ref);
    ASSERT_EQ(a.exit_code, 0) << a.err;
    ASSERT_EQ(b.exit_code, 0) << b.err;
    const auto ja = nlohmann::json::parse(a.out), jb = nlohmann::json::parse(b.out);
    EXPECT_EQ(ja["associated"], jb["associated"]);
    EXPECT_NEAR(ja["scale"].get<double>(), jb["scale"].get<double>(), 1e-9);
    for (const char* group : {"ate_m", "rpe_trans_m", "rpe_rot_deg"})
      for (const char* stat : {"rmse", "mean", "median", "std", "min", "max"})
        EXPECT_NEAR(ja[group][stat].get<double>(), jb[group][stat].get<double>(), 1e-6) << group << "." << stat;
    EXPECT_GT(ja["ate_m"]["rmse"].get<double>(), 0.005) << "the perturbation must show";
  }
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
