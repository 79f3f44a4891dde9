// Contract 5 of DESIGN.md: each kind of bad input gives one clear error line naming the file, line
// or key, the documented exit code, and leaves the cache and the last run's outputs untouched.
#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include <fstream>

#include "tests/e2e/e2e_support.h"

namespace recon::test {
namespace {

class BadInputTest : public ::testing::Test {
 protected:
  void SetUp() override {
    session_ = root_.path() / "rgbd_dataset_freiburg1_desk";
    CopyTree(DeskSession(), session_);
    const CommandResult good = Run({});
    ASSERT_EQ(good.exit_code, 0) << good.err;
    cache_before_ = TreeDigest(work() / "cache");
    run_before_ = TreeDigest(work() / "runs" / "desk");
  }

  std::filesystem::path work() const { return root_.path() / "work"; }

  CommandResult Run(const std::vector<std::string>& extra, const std::filesystem::path& session = {}) {
    std::vector<std::string> args = {"run", (session.empty() ? session_ : session).string(), "--work",
                                     work().string(), "--name", "desk", "-q"};
    args.insert(args.end(), extra.begin(), extra.end());
    return Recon(args);
  }

  // The run failed with `code`, printed exactly one line, an error naming everything in `needles`,
  // and damaged nothing.
  void ExpectCleanFailure(const CommandResult& r, int code, const std::vector<std::string>& needles) {
    EXPECT_EQ(r.exit_code, code) << r.err;
    const auto lines = Lines(r.err);
    ASSERT_EQ(lines.size(), 1u) << r.err;
    EXPECT_EQ(lines[0].rfind("recon: error: ", 0), 0u) << lines[0];
    for (const std::string& n : needles) EXPECT_NE(lines[0].find(n), std::string::npos) << "'" << n << "' in " << lines[0];
    EXPECT_EQ(TreeDigest(work() / "cache"), cache_before_) << "cache entries changed";
    EXPECT_EQ(TreeDigest(work() / "runs" / "desk"), run_before_) << "the last run's folder changed";
  }

  // Line `n` (1-based) of a list file is replaced by `text`.
  void ReplaceLine(const std::string& file, int n, const std::string& text) {
    const auto lines = Lines(ReadFileOrDie(session_ / file));
    std::ofstream out(session_ / file);
    for (int i = 0; i < static_cast<int>(lines.size()); ++i) out << (i + 1 == n ? text : lines[static_cast<size_t>(i)]) << "\n";
  }
  std::string LineOf(const std::string& file, int n) { return Lines(ReadFileOrDie(session_ / file))[static_cast<size_t>(n - 1)]; }
  std::string FileOnLine(const std::string& file, int n) { return LineOf(file, n).substr(LineOf(file, n).find(' ') + 1); }

  TempDir root_{"recon-bad"};
  std::filesystem::path session_;
  std::map<std::string, std::string> cache_before_;
  std::map<std::string, std::string> run_before_;
};

TEST_F(BadInputTest, MissingRgbList) {
  std::filesystem::remove(session_ / "rgb.txt");
  ExpectCleanFailure(Run({}), 3, {"rgb.txt", "missing"});
}

TEST_F(BadInputTest, ListedImageMissing) {
  const std::string image = FileOnLine("rgb.txt", 6);  // line 6: a data line (3 header lines)
  std::filesystem::remove(session_ / image);
  ExpectCleanFailure(Run({}), 3, {image, "rgb.txt:6", "does not exist"});
}

TEST_F(BadInputTest, ListedImageMissingIsSkippedWhenAskedTo) {
  const std::string image = FileOnLine("rgb.txt", 6);
  std::filesystem::remove(session_ / image);
  const CommandResult r = Run({"--set", "decode.on_bad_frame=skip"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto lines = Lines(r.err);
  ASSERT_EQ(lines.size(), 1u) << r.err;
  EXPECT_NE(lines[0].find("warning: skipping"), std::string::npos) << lines[0];
  const auto run = RunJson(work(), "desk");
  EXPECT_EQ(run["frames_used"], 8);
  ASSERT_EQ(run["skipped_frames"].size(), 1u);
  EXPECT_NE(run["skipped_frames"][0]["reason"].get<std::string>().find(image), std::string::npos);
}

TEST_F(BadInputTest, TruncatedPng) {
  const std::string image = FileOnLine("depth.txt", 5);
  std::filesystem::resize_file(session_ / image, std::filesystem::file_size(session_ / image) / 2);
  ExpectCleanFailure(Run({}), 3, {image, "depth.txt:5", "truncated"});
}

TEST_F(BadInputTest, EightBitDepthPng) {
  const std::string image = FileOnLine("depth.txt", 7);
  cv::Mat depth8 = cv::imread((session_ / image).string(), cv::IMREAD_UNCHANGED);
  depth8.convertTo(depth8, CV_8U, 1.0 / 256);
  ASSERT_TRUE(cv::imwrite((session_ / image).string(), depth8));
  ExpectCleanFailure(Run({}), 3, {image, "8-bit", "16-bit"});
}

TEST_F(BadInputTest, UnsortedTimestamps) {
  const std::string a = LineOf("depth.txt", 5), b = LineOf("depth.txt", 6);
  ReplaceLine("depth.txt", 5, b);
  ReplaceLine("depth.txt", 6, a);
  ExpectCleanFailure(Run({}), 3, {"depth.txt:6", "sorted"});
}

TEST_F(BadInputTest, DuplicatedTimestamps) {
  ReplaceLine("rgb.txt", 7, LineOf("rgb.txt", 6));
  ExpectCleanFailure(Run({}), 3, {"rgb.txt:7", "duplicated timestamp"});
}

TEST_F(BadInputTest, MalformedListLine) {
  ReplaceLine("rgb.txt", 8, "1305031453.5 ");
  ExpectCleanFailure(Run({}), 3, {"rgb.txt:8", "expected 'timestamp filename'"});
  ReplaceLine("rgb.txt", 8, "13050x31453.5 rgb/a.png");
  ExpectCleanFailure(Run({}), 3, {"rgb.txt:8", "not a number"});
}

TEST_F(BadInputTest, UnknownConfigKey) {
  const auto config = root_.path() / "my.yaml";
  std::ofstream(config) << "depth_filter:\n  kernel: 5\n  kernal: 7\n";
  ExpectCleanFailure(Run({"--config", config.string()}), 2, {"my.yaml:3", "depth_filter.kernal", "kernel"});
}

TEST_F(BadInputTest, NegativeKernelSize) {
  ExpectCleanFailure(Run({"--set", "depth_filter.kernel=-3"}), 2, {"depth_filter.kernel", "-3", "out of range"});
}

TEST_F(BadInputTest, SessionFolderDoesNotExist) {
  ExpectCleanFailure(Run({}, root_.path() / "no_such_session"), 3, {"no_such_session", "does not exist"});
}

TEST_F(BadInputTest, BadCommandLineIsAUsageError) {
  const CommandResult r = Recon({"run", "--no-such-flag"});
  EXPECT_EQ(r.exit_code, 2);
}

}  // namespace
}  // namespace recon::test
