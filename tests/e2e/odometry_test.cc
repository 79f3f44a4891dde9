// 2D odometry on real TUM data, through the recon executable (issue: 2D front end, "must show").
#include <gtest/gtest.h>

#include "pipeline/core/edge.h"
#include "pipeline/core/trajectory_io.h"
#include "pipeline/eval/interpolate.h"
#include "stages/registration/register_2d.h"
#include "tests/e2e/e2e_support.h"

namespace recon::test {
namespace {

TEST(OdometryTest, DeskRelativePosesWithinOneCentimetreAndOneDegree) {
  TempDir work;
  const CommandResult r = Recon({"run", DeskSession().string(), "--work", work.path().string(), "-q"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto run = RunJson(work.path(), "rgbd_dataset_freiburg1_desk_9frames");
  const auto edges = nlohmann::json::parse(
      ReadFileOrDie(work.path() / "runs" / "rgbd_dataset_freiburg1_desk_9frames" / "edges.json"));
  const auto gt = ReadTumTrajectory(DeskSession() / "groundtruth.txt");
  const auto traj =
      ReadTumTrajectory(work.path() / "runs" / "rgbd_dataset_freiburg1_desk_9frames" / "trajectory.txt");
  ASSERT_EQ(traj.size(), 9u);
  int checked = 0;
  for (const auto& j : edges) {
    const Edge e = EdgeFromJson(j);
    ASSERT_TRUE(e.ok) << "pair " << e.i << "-" << e.j << ": " << e.reason;
    if (e.j != e.i + 1) continue;
    const auto gi = InterpolatePose(gt, traj[static_cast<size_t>(e.i)].t, 0.05);
    const auto gj = InterpolatePose(gt, traj[static_cast<size_t>(e.j)].t, 0.05);
    ASSERT_TRUE(gi && gj);
    const Eigen::Isometry3d err = (gi->inverse() * *gj).inverse() * e.T_i_j;
    EXPECT_LT(TranslationM(err), 0.01) << "pair " << e.i << "-" << e.j;
    EXPECT_LT(RotationDeg(err), 1.0) << "pair " << e.i << "-" << e.j;
    ++checked;
  }
  EXPECT_EQ(checked, 8);
  ASSERT_TRUE(run.contains("metrics"));
  EXPECT_LT(run["metrics"]["ate_m"]["rmse"].get<double>(), 0.02);
}

}  // namespace
}  // namespace recon::test
