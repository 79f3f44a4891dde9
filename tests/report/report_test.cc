// `recon report` end to end: a run of the fr1/desk sample, its report page checked for being
// self-contained, then opened in headless Chromium (Debian's, software WebGL) through
// pipeline/report/web/screenshot.mjs: no script errors, no request leaving the page, the 3D view ready.
#include <gtest/gtest.h>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <array>
#include <cstdio>
#include <cstdlib>
#include <regex>

#include "tests/e2e/e2e_support.h"

namespace recon::test {
namespace {

class ReportTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir("recon-report");
    const CommandResult r =
        Recon({"run", DeskSession().string(), "--work", (dir_->path() / "work").string(), "--name", "desk", "-q"});
    ASSERT_EQ(r.exit_code, 0) << r.err;
  }
  static void TearDownTestSuite() { delete dir_; }
  static std::filesystem::path RunDir() { return dir_->path() / "work" / "runs" / "desk"; }
  static TempDir* dir_;
};
TempDir* ReportTest::dir_ = nullptr;

TEST_F(ReportTest, PageIsSelfContainedAndHasEverySection) {
  const auto out = dir_->path() / "page.html";
  const CommandResult r = Recon({"report", RunDir().string(), "--out", out.string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::string html = ReadFileOrDie(out);
  for (const char* id : {"summary", "stages", "trajectory", "errors", "registration", "loops", "mesh"})
    EXPECT_NE(html.find(std::string("<section id=\"") + id + "\""), std::string::npos) << id;
  EXPECT_NE(html.find("<svg"), std::string::npos);
  // Nothing is fetched from elsewhere: no src/href/url()/import pointing at a network address (SVG's
  // xmlns names are not fetched and are allowed).
  const std::regex remote(R"((src|href)\s*=\s*["']?(https?:)?//|url\(\s*["']?(https?:)?//|import[^;]*["'](https?:)?//)");
  std::smatch m;
  EXPECT_FALSE(std::regex_search(html, m, remote)) << "remote reference: " << m.str();
  // The mesh is embedded, and --no-mesh leaves it out.
  const auto small = dir_->path() / "small.html";
  ASSERT_EQ(Recon({"report", RunDir().string(), "--out", small.string(), "--no-mesh"}).exit_code, 0);
  EXPECT_LT(std::filesystem::file_size(small) + std::filesystem::file_size(RunDir() / "mesh.glb"),
            std::filesystem::file_size(out) + 1);
}

TEST_F(ReportTest, OpensInHeadlessChromiumWithTheMeshShown) {
  ASSERT_EQ(Recon({"report", RunDir().string()}).exit_code, 0);
  const auto shot = dir_->path() / "report.png";
  const CommandResult r = RunCommand({"node", (SourceDir() / "pipeline/report/web/screenshot.mjs").string(),
                                      (RunDir() / "report.html").string(), "--element", "#viewer", shot.string(),
                                      "--timeout", "60000"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_TRUE(j["console_errors"].empty()) << j["console_errors"].dump();
  EXPECT_TRUE(j["page_errors"].empty()) << j["page_errors"].dump();
  EXPECT_TRUE(j["external_requests"].empty()) << j["external_requests"].dump();
  EXPECT_EQ(j["viewer_status"], "ready");
  // A rendered view, not a blank box: more than 5% of the pixels differ from the most common grey
  // (the background) by more than 8 levels. Measured: the viewer of an empty mesh (frame, tool bar,
  // message) 3.8%; fr3/teddy's mesh, small in its view, 9.5%; this desk mesh 13.8%.
  const cv::Mat image = cv::imread(shot.string(), cv::IMREAD_GRAYSCALE);
  ASSERT_FALSE(image.empty()) << shot;
  std::array<size_t, 256> histogram{};
  for (int y = 0; y < image.rows; ++y)
    for (int x = 0; x < image.cols; ++x) ++histogram[image.at<uint8_t>(y, x)];
  const int background = static_cast<int>(std::max_element(histogram.begin(), histogram.end()) - histogram.begin());
  size_t differing = 0;
  for (int v = 0; v < 256; ++v)
    if (std::abs(v - background) > 8) differing += histogram[static_cast<size_t>(v)];
  const double fraction = static_cast<double>(differing) / static_cast<double>(image.total());
  cv::Scalar mean, stddev;
  cv::meanStdDev(image, mean, stddev);
  std::printf("3D view screenshot %dx%d: background grey %d, %.1f%% of pixels differ; grey standard deviation %.1f\n",
              image.cols, image.rows, background, 100 * fraction, stddev[0]);
  EXPECT_GT(fraction, 0.05);
}

TEST_F(ReportTest, MissingRunFolderIsAnInputError) {
  const CommandResult r = Recon({"report", (dir_->path() / "no-such-run").string()});
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_NE(r.err.find("no-such-run"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace recon::test
