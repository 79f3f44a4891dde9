// The check that our image decoders match OpenCV's, shared by the default suite (sample_data) and
// the tests on ../shared (fr3/teddy).
#pragma once

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <filesystem>
#include <string>
#include <vector>

#include "pipeline/core/image_io.h"
#include "tests/support/test_support.h"

namespace recon::test {

// DecodeImage (libpng / libjpeg-turbo) must give exactly what OpenCV's imdecode gives with
// IMREAD_UNCHANGED, which is what the decode stage used before.
inline void ExpectSameAsOpenCv(const std::string& bytes, const std::string& what) {
  const cv::Mat theirs =
      cv::imdecode(cv::Mat(1, static_cast<int>(bytes.size()), CV_8UC1, const_cast<char*>(bytes.data())),
                   cv::IMREAD_UNCHANGED);
  ASSERT_FALSE(theirs.empty()) << what;
  const cv::Mat ours = DecodeImage(bytes);
  ASSERT_EQ(ours.type(), theirs.type()) << what;
  ASSERT_EQ(ours.size(), theirs.size()) << what;
  EXPECT_EQ(cv::norm(ours, theirs, cv::NORM_INF), 0.0) << what;
}

struct DecodedCounts {
  size_t png = 0, jpeg = 0;
};

// Every `step`-th file of each session's rgb/ and depth/ decoded both ways.
inline DecodedCounts ExpectSessionImagesSameAsOpenCv(const std::vector<std::filesystem::path>& sessions, size_t step) {
  DecodedCounts n;
  for (const std::filesystem::path& session : sessions) {
    for (const char* folder : {"rgb", "depth"}) {
      const std::filesystem::path dir = session / folder;
      EXPECT_TRUE(std::filesystem::is_directory(dir)) << dir;
      std::vector<std::filesystem::path> files;
      for (const auto& e : std::filesystem::directory_iterator(dir)) files.push_back(e.path());
      std::sort(files.begin(), files.end());
      for (size_t i = 0; i < files.size(); i += step) {
        (files[i].extension() == ".png" ? n.png : n.jpeg) += 1;
        ExpectSameAsOpenCv(ReadFileOrDie(files[i]), files[i].string());
      }
    }
  }
  return n;
}

}  // namespace recon::test
