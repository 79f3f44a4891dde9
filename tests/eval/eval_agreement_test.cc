// `recon eval`'s numbers against the independent evaluator ../shared/tools/trajeval.py (TUM RGB-D
// definitions): every figure within 1e-6 on real ground truth with perturbed estimates.
#include <gtest/gtest.h>

#include <cstdio>

#include "pipeline/core/fs.h"
#include "tests/eval/eval_support.h"

namespace recon {
namespace {

// Runs trajeval.py on the two files and compares every figure with EvaluateTrajectory on the same files.
AgreementDiff CompareWithTrajeval(const std::vector<StampedPose>& gt, const std::vector<StampedPose>& est,
                               const EvalOptions& opts, const std::vector<std::string>& extra_args) {
  test::TempDir dir("recon-eval");
  WriteFile(dir / "gt.txt", FormatTumTrajectory(gt));
  WriteFile(dir / "est.txt", FormatTumTrajectory(est));
  std::vector<std::string> args = {"/usr/bin/python3",
                                   test::TrajevalScript().string(),
                                   (dir / "gt.txt").string(), (dir / "est.txt").string(), "--json"};
  args.insert(args.end(), extra_args.begin(), extra_args.end());
  const test::CommandResult r = test::RunCommand(args);
  EXPECT_EQ(r.exit_code, 0) << r.err;
  const nlohmann::json ref = nlohmann::json::parse(r.out);

  // Both sides read the same (rounded) files.
  const TrajectoryMetrics m =
      EvaluateTrajectory(ReadTumTrajectory(dir / "gt.txt"), ReadTumTrajectory(dir / "est.txt"), opts);
  EXPECT_EQ(ref.at("associated").get<size_t>(), m.associated);
  EXPECT_EQ(ref.at("estimate_poses").get<size_t>(), m.estimate_poses);
  EXPECT_EQ(ref.at("groundtruth_poses").get<size_t>(), m.groundtruth_poses);
  EXPECT_DOUBLE_EQ(ref.at("rpe_delta_s").get<double>(), m.rpe_delta_s);
  AgreementDiff cmp;
  cmp.max_abs_diff = std::abs(ref.at("scale").get<double>() - m.scale);
  EXPECT_LE(cmp.max_abs_diff, 1e-6);
  ExpectStatsNear(ref.at("ate_m"), m.ate_m, "ate_m", &cmp);
  ExpectStatsNear(ref.at("rpe_trans_m"), m.rpe_trans_m, "rpe_trans_m", &cmp);
  ExpectStatsNear(ref.at("rpe_rot_deg"), m.rpe_rot_deg, "rpe_rot_deg", &cmp);
  // The JSON we write uses the same names for the same values.
  const nlohmann::json ours = MetricsToJson(m);
  for (const char* key : {"associated", "estimate_poses", "groundtruth_poses", "scale", "rpe_delta_s"})
    EXPECT_NEAR(ours.at(key).get<double>(), ref.at(key).get<double>(), 1e-6) << key;
  for (const char* key : {"ate_m", "rpe_trans_m", "rpe_rot_deg"})
    for (const auto& item : ref.at(key).items())
      EXPECT_NEAR(ours.at(key).at(item.key()).get<double>(), item.value().get<double>(), 1e-6) << key;
  std::printf("[ trajeval ] %zu associated, max |ours - trajeval| = %.3g\n", m.associated, cmp.max_abs_diff);
  return cmp;
}

TEST(EvalAgreementTest, Se3MatchesTrajeval) {
  const std::vector<StampedPose> gt = RealGroundTruth(600);
  CompareWithTrajeval(gt, Perturb(gt, {}), EvalOptions(), {});
}

TEST(EvalAgreementTest, Sim3MatchesTrajeval) {
  const std::vector<StampedPose> gt = RealGroundTruth(600);
  Perturbation p;
  p.scale = 0.62;
  p.seed = 2;
  EvalOptions opts;
  opts.sim3 = true;
  const AgreementDiff cmp = CompareWithTrajeval(gt, Perturb(gt, p), opts, {"--sim3"});
  EXPECT_LE(cmp.max_abs_diff, 1e-6);
}

TEST(EvalAgreementTest, OtherRpeDeltaAndMaxDtMatchTrajeval) {
  const std::vector<StampedPose> gt = RealGroundTruth(500);
  Perturbation p;
  p.seed = 3;
  EvalOptions opts;
  opts.rpe_delta = 0.37;
  opts.max_dt = 0.01;
  CompareWithTrajeval(gt, Perturb(gt, p), opts, {"--rpe-delta", "0.37", "--max-dt", "0.01"});
}

TEST(EvalAgreementTest, DenseEstimateCompetingForSparseGroundTruthMatchesTrajeval) {
  // Ground truth at 10 Hz, estimate at 100 Hz: many estimates compete for each ground-truth pose,
  // which exercises the greedy one-to-one association.
  const std::vector<StampedPose> full = RealGroundTruth(800);
  std::vector<StampedPose> sparse;
  for (size_t i = 0; i < full.size(); i += 10) sparse.push_back(full[i]);
  Perturbation p;
  p.stride = 1;
  p.jitter_s = 0.008;
  p.seed = 4;
  const AgreementDiff cmp = CompareWithTrajeval(sparse, Perturb(full, p), EvalOptions(), {});
  EXPECT_LE(cmp.max_abs_diff, 1e-6);
}

TEST(EvalAgreementTest, TextOutputMatchesTrajeval) {
  const std::vector<StampedPose> gt = RealGroundTruth(400);
  test::TempDir dir("recon-eval");
  WriteFile(dir / "gt.txt", FormatTumTrajectory(gt));
  WriteFile(dir / "est.txt", FormatTumTrajectory(Perturb(gt, {})));
  const test::CommandResult r = test::RunCommand(
      {"/usr/bin/python3", test::TrajevalScript().string(),
       (dir / "gt.txt").string(), (dir / "est.txt").string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const TrajectoryMetrics m =
      EvaluateTrajectory(ReadTumTrajectory(dir / "gt.txt"), ReadTumTrajectory(dir / "est.txt"), EvalOptions());
  EXPECT_EQ(FormatMetrics(m), r.out);
}

}  // namespace
}  // namespace recon
