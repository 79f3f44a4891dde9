// `recon batch` end to end: three sessions under one root, one of them broken. The batch goes on past
// the broken one, writes the CSV / JSON summary and the HTML index (linking the good run's report),
// and exits with the failed session's code.
#include <gtest/gtest.h>

#include "tests/e2e/e2e_support.h"

namespace recon::test {
namespace {

TEST(BatchTest, RunsEverySessionGoesOnPastAFailureAndSummarises) {
  TempDir dir("recon-batch");
  const auto root = dir / "sessions";
  std::filesystem::create_directories(root / "fr1");
  CopyTree(DeskSession(), root / "fr1" / "rgbd_dataset_freiburg1_desk");
  CopyTree(DeskSession(), root / "fr1" / "rgbd_dataset_freiburg1_desk_broken");
  CopyTree(DeskSession(), root / "fr1" / "rgbd_dataset_freiburg1_desk_copy");  // the shared cache serves it
  std::filesystem::remove(root / "fr1" / "rgbd_dataset_freiburg1_desk_broken" / "depth.txt");
  const auto work = dir / "work";
  const CommandResult r = Recon({"batch", root.string(), "--work", work.string(), "--jobs", "2"});
  EXPECT_EQ(r.exit_code, 3) << r.err;  // the broken session's: bad input
  EXPECT_NE(r.err.find("fr1__rgbd_dataset_freiburg1_desk_broken"), std::string::npos) << r.err;

  const auto summary = nlohmann::json::parse(ReadFileOrDie(work / "batch" / "summary.json"));
  ASSERT_EQ(summary["sessions"].size(), 3u) << summary.dump(1);
  const auto& good = summary["sessions"][0];
  const auto& bad = summary["sessions"][1];
  const auto& copy = summary["sessions"][2];
  EXPECT_EQ(copy["session"], "fr1/rgbd_dataset_freiburg1_desk_copy");
  EXPECT_EQ(copy["status"], "ok");
  EXPECT_EQ(copy["frames"], 9);
  EXPECT_EQ(good["session"], "fr1/rgbd_dataset_freiburg1_desk");
  EXPECT_EQ(good["status"], "ok");
  EXPECT_EQ(good["frames"], 9);
  ASSERT_TRUE(good["ate_rmse_m"].is_number()) << good.dump();
  // The same figure the run itself recorded.
  EXPECT_DOUBLE_EQ(good["ate_rmse_m"].get<double>(),
                   RunJson(work, "fr1__rgbd_dataset_freiburg1_desk")["metrics"]["ate_m"]["rmse"].get<double>());
  EXPECT_EQ(bad["status"], "failed");
  EXPECT_EQ(bad["exit_code"], 3);
  EXPECT_NE(bad["error"].get<std::string>().find("depth.txt"), std::string::npos) << bad.dump();

  const std::vector<std::string> csv = Lines(ReadFileOrDie(work / "batch" / "summary.csv"));
  ASSERT_EQ(csv.size(), 4u);  // header + one line per session
  EXPECT_NE(csv[1].find("fr1/rgbd_dataset_freiburg1_desk,"), std::string::npos);
  EXPECT_NE(csv[2].find("failed"), std::string::npos);
  EXPECT_NE(csv[3].find(",ok,"), std::string::npos);

  EXPECT_TRUE(std::filesystem::exists(work / "runs" / "fr1__rgbd_dataset_freiburg1_desk" / "report.html"));
  const std::string index = ReadFileOrDie(work / "batch" / "index.html");
  EXPECT_NE(index.find("../runs/fr1__rgbd_dataset_freiburg1_desk/report.html"), std::string::npos);
  EXPECT_NE(index.find("../runs/fr1__rgbd_dataset_freiburg1_desk_copy/report.html"), std::string::npos);
}

TEST(BatchTest, RootWithoutSessionsIsAnInputError) {
  TempDir dir("recon-batch-empty");
  std::filesystem::create_directories(dir / "empty" / "nothing_here");
  const CommandResult r = Recon({"batch", (dir / "empty").string(), "--work", (dir / "work").string()});
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_NE(r.err.find("empty"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace recon::test
