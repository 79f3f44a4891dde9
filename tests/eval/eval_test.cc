#include "pipeline/eval/trajectory_metrics.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "pipeline/core/error.h"
#include "pipeline/core/fs.h"
#include "pipeline/core/trajectory_io.h"
#include "tests/eval/eval_support.h"
#include "tests/support/test_support.h"

namespace recon {
namespace {

TEST(EvalTest, IdenticalTrajectoriesHaveZeroError) {
  const std::vector<StampedPose> gt = RealGroundTruth(300);
  const TrajectoryMetrics m = EvaluateTrajectory(gt, gt, EvalOptions());
  EXPECT_EQ(m.associated, gt.size());
  EXPECT_NEAR(m.ate_m.rmse, 0.0, 1e-12);
  EXPECT_NEAR(m.ate_m.max, 0.0, 1e-12);
  EXPECT_DOUBLE_EQ(m.scale, 1.0);
  ASSERT_TRUE(m.rpe_trans_m && m.rpe_rot_deg);
  EXPECT_NEAR(m.rpe_trans_m->max, 0.0, 1e-12);
  // arccos of a trace within a few ulps of 3: the angle's floor is ~1e-6 deg (trajeval.py's formula).
  EXPECT_LT(m.rpe_rot_deg->max, 1e-5);
  EXPECT_TRUE(m.gt_from_est.isApprox(Eigen::Isometry3d::Identity(), 1e-12));
}

TEST(EvalTest, RigidlyMovedTrajectoryAlignsToZeroError) {
  const std::vector<StampedPose> gt = RealGroundTruth(300);
  std::mt19937 rng(7);
  const Eigen::Isometry3d moved_from_gt = RandomRigid(rng, 1.0, 2.0);
  std::vector<StampedPose> est = gt;
  for (StampedPose& p : est) p.world_from_cam = moved_from_gt * p.world_from_cam;
  const TrajectoryMetrics m = EvaluateTrajectory(gt, est, EvalOptions());
  EXPECT_LT(m.ate_m.rmse, 1e-9);
  EXPECT_LT(m.rpe_trans_m->rmse, 1e-9);
  EXPECT_TRUE(m.gt_from_est.isApprox(moved_from_gt.inverse(), 1e-9));

  // With a scale as well, Sim3 recovers it.
  for (StampedPose& p : est) p.world_from_cam.translation() *= 0.25;
  EvalOptions sim3;
  sim3.sim3 = true;
  const TrajectoryMetrics s = EvaluateTrajectory(gt, est, sim3);
  EXPECT_NEAR(s.scale, 4.0, 1e-9);
  EXPECT_LT(s.ate_m.rmse, 1e-9);
  EXPECT_LT(s.rpe_trans_m->rmse, 1e-9);
  // SE3 cannot explain the scale.
  EXPECT_GT(EvaluateTrajectory(gt, est, EvalOptions()).ate_m.rmse, 0.01);
}

TEST(EvalTest, UnsortedInputGivesTheSameResult) {
  const std::vector<StampedPose> gt = RealGroundTruth(300);
  std::vector<StampedPose> est = Perturb(gt, {});  // shuffled
  std::vector<StampedPose> sorted = est;
  std::sort(sorted.begin(), sorted.end(), [](const StampedPose& a, const StampedPose& b) { return a.t < b.t; });
  std::vector<StampedPose> gt_reversed(gt.rbegin(), gt.rend());
  EXPECT_EQ(MetricsToJson(EvaluateTrajectory(gt_reversed, est, EvalOptions()), true),
            MetricsToJson(EvaluateTrajectory(gt, sorted, EvalOptions()), true));
}

TEST(EvalTest, PerPoseErrorsMatchTheStatistics) {
  const std::vector<StampedPose> gt = RealGroundTruth(300);
  const TrajectoryMetrics m = EvaluateTrajectory(gt, Perturb(gt, {}), EvalOptions());
  ASSERT_EQ(m.ate_per_pose.size(), m.associated);
  double sum_sq = 0;
  for (size_t k = 0; k < m.ate_per_pose.size(); ++k) {
    sum_sq += m.ate_per_pose[k].error_m * m.ate_per_pose[k].error_m;
    if (k > 0) {
      EXPECT_LT(m.ate_per_pose[k - 1].t, m.ate_per_pose[k].t);
    }
  }
  EXPECT_NEAR(std::sqrt(sum_sq / m.associated), m.ate_m.rmse, 1e-12);
  const nlohmann::json j = MetricsToJson(m, true);
  EXPECT_EQ(j.at("ate_per_pose").at("error_m").size(), m.associated);
  EXPECT_FALSE(MetricsToJson(m).contains("ate_per_pose"));
}

TEST(EvalTest, ShortTrajectoryHasNoRpe) {
  const std::vector<StampedPose> gt = RealGroundTruth(50);  // 0.5 s < Δ = 1 s
  const TrajectoryMetrics m = EvaluateTrajectory(gt, gt, EvalOptions());
  EXPECT_FALSE(m.rpe_trans_m.has_value());
  EXPECT_TRUE(MetricsToJson(m).at("rpe_trans_m").is_null());
  EXPECT_EQ(FormatMetrics(m).find("RPE"), std::string::npos);
}

TEST(EvalTest, TooFewAssociatedPosesIsAnInputError) {
  const std::vector<StampedPose> gt = RealGroundTruth(100);
  std::vector<StampedPose> est = {gt[0], gt[50]};
  est.push_back(gt[99]);
  est.back().t += 0.5;  // nothing within 0.02 s
  try {
    EvaluateTrajectory(gt, est, EvalOptions());
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("only 2 "), std::string::npos) << what;
    EXPECT_NE(what.find("0.02 s"), std::string::npos) << what;
  }
  EXPECT_THROW(EvaluateTrajectory(gt, {}, EvalOptions()), InputError);
}

TEST(EvalTest, DuplicatedTimestampsAreAnInputError) {
  // trajeval.py would pick one of the two poses depending on numpy's (unstable) sort: refuse.
  const std::vector<StampedPose> gt = RealGroundTruth(100);
  std::vector<StampedPose> est = gt;
  est[40].t = est[41].t;
  try {
    EvaluateTrajectory(gt, est, EvalOptions());
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("estimate: two poses have the timestamp"), std::string::npos) << e.what();
  }
  EXPECT_THROW(EvaluateTrajectory(est, gt, EvalOptions()), InputError);
}

TEST(EvalTest, OptionsAreChecked) {
  EvalOptions opts;
  EXPECT_NO_THROW(opts.Check());
  opts.max_dt = -1;
  EXPECT_THROW(opts.Check(), OptionError);
  opts = EvalOptions();
  opts.rpe_delta = 0;
  EXPECT_THROW(opts.Check(), OptionError);
  EXPECT_EQ(FieldNames([&](OptionVisitor& v) { opts.Describe(v); }),
            (std::vector<std::string>{"max_dt", "rpe_delta", "sim3", "pair_tolerance_m", "pair_tolerance_deg"}));
}

TEST(EvalTest, UmeyamaRecoversAKnownSimilarity) {
  std::mt19937 rng(11);
  std::normal_distribution<double> normal(0.0, 1.0);
  Eigen::Matrix3Xd src(3, 20);
  for (int c = 0; c < src.cols(); ++c) src.col(c) = Eigen::Vector3d(normal(rng), normal(rng), normal(rng));
  const Eigen::Isometry3d t = RandomRigid(rng, 2.0, 3.0);
  const Eigen::Matrix3Xd dst = (1.7 * (t.linear() * src)).colwise() + t.translation();
  const Similarity s = UmeyamaAlignment(src, dst, true);
  EXPECT_NEAR(s.scale, 1.7, 1e-12);
  EXPECT_TRUE(s.rotation.isApprox(t.linear(), 1e-12));
  EXPECT_TRUE(s.translation.isApprox(t.translation(), 1e-12));
  EXPECT_NEAR(UmeyamaAlignment(src, dst, false).scale, 1.0, 0.0);
}

}  // namespace
}  // namespace recon
