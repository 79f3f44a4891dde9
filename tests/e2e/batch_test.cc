// `recon batch` end to end: three sessions under one root, one of them broken. The batch goes on past
// the broken one, writes the CSV / JSON summary and the HTML index (linking the good run's report),
// and exits with the failed session's code. And a root as users build one: symlinks to sessions kept
// elsewhere, and folders batch cannot read as sessions, each of which must be reported, not dropped.
#include <gtest/gtest.h>

#include <fstream>
#include <set>

#include "tests/e2e/e2e_support.h"

namespace recon::test {
namespace {

namespace fs = std::filesystem;

// A file with a few bytes: the folders batch must skip are recognised by their names alone.
void Touch(const fs::path& p) {
  fs::create_directories(p.parent_path());
  std::ofstream(p) << "not an image";
}

// The reason summary.json's `skipped` gives for `path`; "" when it is not listed.
std::string SkipReason(const nlohmann::json& summary, const std::string& path) {
  for (const auto& s : summary["skipped"])
    if (s["path"] == path) return s["reason"].get<std::string>();
  return "";
}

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
  EXPECT_EQ(bad["failed_json"], "") << "it failed reading its lists, before its run began";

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

// A session that fails once its run has begun (a truncated depth image, in decode) has its failed
// attempt's record in WORK/runs/NAME.failed, linked from the summary and the index.
TEST(BatchTest, FailedSessionLinksItsFailedAttempt) {
  TempDir dir("recon-batch-failed");
  const auto root = dir / "sessions";
  const fs::path session = root / "rgbd_dataset_freiburg1_desk_truncated";
  fs::create_directories(root);
  CopyTree(DeskSession(), session);
  fs::path depth;
  for (const auto& e : fs::directory_iterator(session / "depth")) depth = std::max(depth, e.path());
  fs::resize_file(depth, fs::file_size(depth) / 2);
  const auto work = dir / "work";
  const CommandResult r = Recon({"batch", root.string(), "--work", work.string()});
  EXPECT_EQ(r.exit_code, 3) << r.err;
  const auto summary = nlohmann::json::parse(ReadFileOrDie(work / "batch" / "summary.json"));
  ASSERT_EQ(summary["sessions"].size(), 1u);
  const std::string failed = "../runs/rgbd_dataset_freiburg1_desk_truncated.failed/run.failed.json";
  EXPECT_EQ(summary["sessions"][0]["failed_json"], failed);
  const auto record = nlohmann::json::parse(ReadFileOrDie(work / "batch" / failed));
  EXPECT_EQ(record["error"]["stage"], "decode");
  EXPECT_NE(record["error"]["message"].get<std::string>().find("truncated"), std::string::npos) << record;
  EXPECT_NE(ReadFileOrDie(work / "batch" / "index.html").find(failed), std::string::npos);
  EXPECT_FALSE(fs::exists(work / "runs" / "rgbd_dataset_freiburg1_desk_truncated"));
}

TEST(BatchTest, NamesRunsAsWrittenUnderSymlinksAndReportsEveryFolderItSkips) {
  TempDir dir("recon-batch-links");
  const fs::path store = dir / "store";  // where the sessions really are
  fs::create_directories(store / "groups");
  CopyTree(DeskSession(), store / "desk");
  CopyTree(DeskSession(), store / "groups" / "desk2");
  Touch(store / "groups" / "notes" / "README.txt");  // beside a session: reported as group/notes
  const fs::path root = dir / "root";
  fs::create_directories(root);
  fs::create_directory_symlink(store / "desk", root / "desk_link");
  fs::create_directory_symlink(store / "groups", root / "group");  // a grouping folder, itself not reported
  // Named like group/desk2's run: the later one in folder order gets "~2".
  fs::create_directory_symlink(store / "desk", root / "group__desk2");
  fs::create_directory_symlink(store / "unmounted", root / "gone");
  Touch(root / "euroc" / "mav0" / "cam0" / "data.csv");
  fs::create_directories(root / "euroc" / "mav0" / "cam0" / "data");
  fs::create_directories(root / ".hidden");  // left out silently, as is the work directory inside ROOT
  const fs::path work = root / "work";
  fs::create_directories(work);
  // The link names say nothing of the sensor (the folder-name preset would come from "desk_link").
  const CommandResult r = Recon({"batch", root.string(), "--work", work.string(), "--set", "decode.sensor=tum_fr1"});
  ASSERT_EQ(r.exit_code, 0) << r.err;  // skipped folders do not fail the batch

  const auto summary = nlohmann::json::parse(ReadFileOrDie(work / "batch" / "summary.json"));
  ASSERT_EQ(summary["sessions"].size(), 3u) << summary.dump(1);
  const fs::path root_as_written = fs::absolute(root).lexically_normal();
  const std::vector<std::pair<std::string, std::string>> expected = {
      {"desk_link", "desk_link"}, {"group/desk2", "group__desk2"}, {"group__desk2", "group__desk2~2"}};
  for (size_t i = 0; i < expected.size(); ++i) {
    const auto& s = summary["sessions"][i];
    EXPECT_EQ(s["session"], expected[i].first) << s.dump();
    EXPECT_EQ(s["run"], expected[i].second) << s.dump();
    EXPECT_EQ(s["path"], (root_as_written / expected[i].first).string()) << s.dump();  // not resolved
    EXPECT_EQ(s["status"], "ok") << s.dump();
    EXPECT_EQ(s["frames"], 9) << s.dump();
    EXPECT_TRUE(fs::exists(work / "runs" / expected[i].second / "run.json")) << expected[i].second;
  }
  std::set<std::string> runs;  // nothing named after the resolved paths ("..__..__tmp__...")
  for (const auto& e : fs::directory_iterator(work / "runs"))
    if (e.path().filename().string()[0] != '.') runs.insert(e.path().filename().string());
  EXPECT_EQ(runs, (std::set<std::string>{"desk_link", "group__desk2", "group__desk2~2"}));

  // Exactly these, in path order: not .hidden, not the work directory, not the grouping folder.
  ASSERT_EQ(summary["skipped"].size(), 3u) << summary["skipped"].dump(1);
  EXPECT_EQ(summary["skipped"][0]["path"], "euroc");
  EXPECT_EQ(summary["skipped"][1]["path"], "gone");
  EXPECT_EQ(summary["skipped"][2]["path"], "group/notes");
  const std::string euroc = SkipReason(summary, "euroc");
  const std::string notes = SkipReason(summary, "group/notes");
  // What was expected, then what was found.
  for (const std::string& reason : {euroc, notes})
    EXPECT_NE(reason.find("no rgb.txt/depth.txt or color/depth folders"), std::string::npos) << reason;
  EXPECT_NE(euroc.find("EuRoC/ASL recording (mav0/)"), std::string::npos) << euroc;
  EXPECT_NE(notes.find("found README.txt"), std::string::npos) << notes;
  const std::string gone = SkipReason(summary, "gone");
  EXPECT_NE(gone.find("unmounted, which does not exist"), std::string::npos) << gone;
  EXPECT_EQ(summary["exit_code"], 0);

  // One warning per skipped folder, before the first session starts.
  const size_t first_start = r.err.find("batch: start");
  ASSERT_NE(first_start, std::string::npos) << r.err;
  for (const char* f : {"euroc", "gone", "group/notes"}) {
    const size_t at = r.err.find(std::string("batch: skipping ") + f + ": ");
    EXPECT_LT(at, first_start) << f << "\n" << r.err;  // npos (not found) fails too
  }
  size_t warnings = 0;
  for (size_t at = 0; (at = r.err.find("batch: skipping ", at)) != std::string::npos; ++at) ++warnings;
  EXPECT_EQ(warnings, 3u) << r.err;
  EXPECT_EQ(r.err.find("skipping .hidden"), std::string::npos) << r.err;
  EXPECT_EQ(r.err.find("skipping work"), std::string::npos) << r.err;

  const std::vector<std::string> csv = Lines(ReadFileOrDie(work / "batch" / "summary.csv"));
  ASSERT_EQ(csv.size(), 7u);  // header, 3 sessions, 3 skipped
  EXPECT_EQ(csv[4].rfind("euroc,,,skipped,", 0), 0u) << csv[4];
  EXPECT_NE(csv[4].find("mav0/"), std::string::npos) << csv[4];
  const std::string index = ReadFileOrDie(work / "batch" / "index.html");
  EXPECT_NE(index.find("<td>euroc</td><td class=\"skipped\">skipped</td>"), std::string::npos);
  EXPECT_NE(index.find("../runs/group__desk2/run.json"), std::string::npos);
}

TEST(BatchTest, RootWithoutSessionsIsAnInputError) {
  TempDir dir("recon-batch-empty");
  std::filesystem::create_directories(dir / "empty" / "nothing_here");
  const CommandResult r = Recon({"batch", (dir / "empty").string(), "--work", (dir / "work").string()});
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_NE(r.err.find("empty"), std::string::npos) << r.err;
  // The folder that was there, and why it is not a session.
  EXPECT_NE(r.err.find("skipping nothing_here: no rgb.txt/depth.txt or color/depth folders, here or in a "
                       "subfolder; empty folder"),
            std::string::npos)
      << r.err;
}

}  // namespace
}  // namespace recon::test
