// recon localize on real sequences (../shared): fr3/teddy and the fr3/cabinet keyframes cut into
// halves by frame index, the second half placed in the first's map and measured in the map's frame
// through the first half's own ground-truth alignment; fr1/desk against the teddy map is placed nowhere.
#include <gtest/gtest.h>

#include "tests/e2e/e2e_support.h"

namespace recon::test {
namespace {

namespace fs = std::filesystem;

// The second half in the first's map: {RMSE in the map's frame, frames with a pose, frames}.
nlohmann::json LocaliseHalves(const fs::path& session, size_t half, size_t frames, const TempDir& tmp) {
  // The halves keep the sequence's folder name (its camera preset comes from it).
  const fs::path a = tmp.path() / "a" / session.filename(), b = tmp.path() / "b" / session.filename();
  const fs::path work = tmp.path() / "work";
  CutSession(session, a, 0, half);
  CutSession(session, b, half, frames);
  const CommandResult ra = Recon({"run", a.string(), "--work", work.string(), "--name", "a", "-q"});
  EXPECT_EQ(ra.exit_code, 0) << ra.err;
  const CommandResult l =
      Recon({"localize", (work / "runs/a").string(), b.string(), "--work", work.string(), "--name", "b", "-q"});
  EXPECT_EQ(l.exit_code, 0) << l.err;
  std::printf("%s", l.out.c_str());
  return RunJson(work, "b")["localize"];
}

TEST(LocalizeShared, TeddysSecondHalfIsWithinTwoCentimetresInTheFirstHalfsMap) {
  TempDir tmp("recon-localize-shared");
  const nlohmann::json loc = LocaliseHalves(SharedDataDir() / "rgbd_dataset_freiburg3_teddy_200frames", 100, 200, tmp);
  ASSERT_TRUE(loc.value("localised", false)) << loc.dump(1);
  EXPECT_EQ(loc["localised_frames"], loc["frames"]);
  const nlohmann::json& err = loc["ate_in_map_frame"];
  std::printf("teddy halves in the map's frame: RMSE %.4f m, median %.4f m / %.2f deg (map's own %.4f m)\n",
              err["rmse_m"].get<double>(), err["median_m"].get<double>(), err["median_rotation_deg"].get<double>(),
              err["map_own"]["rmse_m"].get<double>());
  EXPECT_LE(err["rmse_m"].get<double>(), 0.02) << err.dump(1);
  EXPECT_GE(err["associated"].get<int>(), 90);
}

// The cabinet is a box: 3D placements alone agree on poses turned 90 and 180 degrees. Placed the right
// way round, its second half is as good as the first half's own map allows (that map has no loop, and
// its own error is 0.0226 m): the 0.02 m that teddy meets is not claimed here.
TEST(LocalizeShared, CabinetsSecondHalfIsPlacedTheRightWayRound) {
  TempDir tmp("recon-localize-shared");
  const nlohmann::json loc =
      LocaliseHalves(SourceDir() / "sample_data" / "rgbd_dataset_freiburg3_cabinet_keyframes", 29, 58, tmp);
  ASSERT_TRUE(loc.value("localised", false)) << loc.dump(1);
  const nlohmann::json& err = loc["ate_in_map_frame"];
  std::printf("cabinet halves in the map's frame: RMSE %.4f m, median %.2f deg (map's own %.4f m)\n",
              err["rmse_m"].get<double>(), err["median_rotation_deg"].get<double>(),
              err["map_own"]["rmse_m"].get<double>());
  EXPECT_LE(err["median_rotation_deg"].get<double>(), 3.0) << err.dump(1);
  EXPECT_LE(err["rmse_m"].get<double>(), 2 * err["map_own"]["rmse_m"].get<double>()) << err.dump(1);
}

TEST(LocalizeShared, DeskIsPlacedNowhereInTheTeddyMap) {
  TempDir tmp("recon-localize-shared");
  const fs::path work = tmp.path() / "work";
  ASSERT_EQ(Recon({"run", (SharedDataDir() / "rgbd_dataset_freiburg3_teddy_200frames").string(), "--work",
                   work.string(), "--name", "teddy", "-q"})
                .exit_code,
            0);
  const CommandResult l = Recon(
      {"localize", (work / "runs/teddy").string(), DeskSession().string(), "--work", work.string(), "--name", "desk"});
  ASSERT_EQ(l.exit_code, 0) << l.err;
  EXPECT_NE(l.out.find("localised: 0 of 9 frames"), std::string::npos) << l.out;
  EXPECT_FALSE(RunJson(work, "desk")["localize"]["localised"].get<bool>());
}

}  // namespace
}  // namespace recon::test
