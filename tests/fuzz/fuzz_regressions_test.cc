// One test per crash the fuzz harnesses found (and per input written for the same fault by hand):
// the input in tests/fuzz/regressions/NAME/ now gets the clear outcome its parser promises. The replay
// tests (fuzz_replay_NAME) run the same files through the harnesses' own checks.
#include <gtest/gtest.h>

#include <algorithm>
#include <functional>
#include <string>

#include "pipeline/cache/cache.h"
#include "pipeline/core/error.h"
#include "pipeline/core/fs.h"
#include "pipeline/core/image_io.h"
#include "pipeline/core/log.h"
#include "pipeline/config/config.h"
#include "stages/decode/session.h"
#include "stages/decode/session_yaml.h"
#include "tests/support/test_support.h"

namespace recon {
namespace {

std::string Regression(const std::string& harness, const std::string& file) {
  return test::ReadFileOrDie(test::SourceDir() / "tests" / "fuzz" / "regressions" / harness / file);
}

// The message of the recon::Error `fn` throws ("" when it throws none).
std::string ErrorOf(const std::function<void()>& fn) {
  try {
    fn();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

// Records the largest buffer cv::Mat is asked for while installed as OpenCV's default allocator (the
// decoders allocate their images through it). A memory bomb shows as a huge request even where the
// allocation then fails cleanly.
class LargestMatAllocation : public cv::MatAllocator {
 public:
  LargestMatAllocation() : std_(cv::Mat::getStdAllocator()), previous_(cv::Mat::getDefaultAllocator()) {
    cv::Mat::setDefaultAllocator(this);
  }
  ~LargestMatAllocation() override { cv::Mat::setDefaultAllocator(previous_); }
  cv::UMatData* allocate(int dims, const int* sizes, int type, void* data, size_t* step, cv::AccessFlag flags,
                         cv::UMatUsageFlags usage) const override {
    double bytes = CV_ELEM_SIZE(type);
    for (int i = 0; i < dims; ++i) bytes *= sizes[i];
    largest = std::max(largest, bytes);
    return std_->allocate(dims, sizes, type, data, step, flags, usage);
  }
  bool allocate(cv::UMatData* u, cv::AccessFlag access, cv::UMatUsageFlags usage) const override {
    return std_->allocate(u, access, usage);
  }
  void deallocate(cv::UMatData* u) const override { std_->deallocate(u); }

  mutable double largest = 0;  // bytes

 private:
  cv::MatAllocator* std_;
  cv::MatAllocator* previous_;
};

// A progressive JPEG whose header claims 65474 x 5396 pixels and whose data then ends: libjpeg-turbo
// allocated and cleared the coefficients of the whole image before noticing (over 10 s: a hang).
TEST(FuzzRegressionTest, JpegClaimingAHugeImageIsRejectedAtOnce) {
  const std::string bytes = Regression("image", "jpeg_huge_progressive_header.jpg");
  EXPECT_FALSE(ImageSizeAllowed(65474, 5396));
  const LargestMatAllocation allocation;
  EXPECT_TRUE(DecodeImage(bytes).empty());
  EXPECT_LT(allocation.largest, 1e6);
}

// An image blob whose header claims 6 x 973082632 pixels of 65 channels (380 GB): the decoder allocated
// for it before looking at the compressed data (which records its real size).
TEST(FuzzRegressionTest, ImageBlobClaimingMorePixelsThanItHoldsIsRejected) {
  {
    const LargestMatAllocation allocation;
    EXPECT_TRUE(DecodeImageBlob(Regression("image_blob", "huge_rows_cols.rcim")).empty());
    EXPECT_LT(allocation.largest, 1e6);
  }
  // A real blob stays readable.
  const cv::Mat small(3, 5, CV_16UC1, cv::Scalar(1234));
  const cv::Mat back = DecodeImageBlob(EncodeImageBlob(small));
  ASSERT_EQ(back.size(), small.size());
  EXPECT_EQ(back.at<uint16_t>(2, 4), 1234);
}

// A depth EXR (ZIP) whose data window claims 60001 x 60001 pixels: OpenEXR and the decoder allocated
// for all of them before reading a line. Now refused, with the size in the reason.
TEST(FuzzRegressionTest, ExrWithAHugeDataWindowIsRefusedWithAReason) {
  cv::Mat depth;
  std::string error;
  const LargestMatAllocation allocation;
  EXPECT_FALSE(DecodeDepthExr(Regression("exr", "huge_data_window_zip.exr"), &depth, &error));
  EXPECT_LT(allocation.largest, 1e6);
  EXPECT_NE(error.find("data window 60001 x 60001"), std::string::npos) << error;
}

// session.yaml's camera.width: 1e20 was converted to int unchecked (undefined behaviour).
TEST(FuzzRegressionTest, SessionYamlImageSizeMustBeAWholeNumberOfPixels) {
  const std::string error =
      ErrorOf([] { ParseSessionYaml(Regression("session_yaml", "width_1e20.yaml"), "session.yaml"); });
  EXPECT_NE(error.find("session.yaml:1: camera.width: expected a whole number of pixels"), std::string::npos) << error;
}

// session.yaml's imu.time_offset: .inf (YAML's infinity) was accepted; no value of a session.yaml may be
// infinite or NaN.
TEST(FuzzRegressionTest, SessionYamlNumbersMustBeFinite) {
  const std::string error =
      ErrorOf([] { ParseSessionYaml(Regression("session_yaml", "imu_time_offset_inf.yaml"), "session.yaml"); });
  EXPECT_NE(error.find("session.yaml:4: imu.time_offset: expected a finite number, not .inf"), std::string::npos)
      << error;
  for (const char* bad : {".nan", "-.inf", ".Inf"}) {
    const std::string text = std::string("depth_scale: ") + bad + "\n";
    EXPECT_NE(ErrorOf([&] { ParseSessionYaml(text, "s.yaml"); }).find("s.yaml:1: depth_scale: expected a finite number"),
              std::string::npos)
        << bad;
  }
}

// camera_intrinsic.json: a width of 1e20 was converted to int unchecked, and a negative focal length
// was accepted as a camera.
TEST(FuzzRegressionTest, IntrinsicJsonMustDescribeACamera) {
  test::TempDir dir;
  const std::filesystem::path s = dir / "session";
  CreateDirectories(s / "color");
  CreateDirectories(s / "depth");
  WriteFile(s / "color" / "0.jpg", "");  // never opened: ReadSession reads names and metadata only
  WriteFile(s / "depth" / "0.png", "");
  for (const auto& [file, expected] :
       {std::pair<std::string, std::string>{"width_1e20.json", "'width' must be a whole number of pixels"},
        {"negative_focal_length.json", "the focal lengths (intrinsic_matrix[0] and [4]) must be positive"}}) {
    WriteFile(s / "camera_intrinsic.json", Regression("intrinsic_json", file));
    const std::string error = ErrorOf([&] { ReadSession(s, DecodeOptions()); });
    EXPECT_NE(error.find("camera_intrinsic.json: " + expected), std::string::npos) << file << ": " << error;
  }
}

// A depth EXR whose attribute "pixelAspectRati\x01" claims 0x3f800000 bytes (the float 1.0 read as a
// size): OpenEXR allocated and cleared 1 GB for it (seconds per input). The header check refuses it.
TEST(FuzzRegressionTest, ExrAttributeLargerThanTheFileIsRefused) {
  cv::Mat depth;
  std::string error;
  EXPECT_FALSE(DecodeDepthExr(Regression("exr", "attribute_size_1gb.exr"), &depth, &error));
  EXPECT_NE(error.find("header is truncated"), std::string::npos) << error;
}

// session.yaml "format:" holding a map: yaml-cpp's bad-conversion exception escaped the parser.
TEST(FuzzRegressionTest, SessionYamlMapWhereTextBelongsIsAnInputError) {
  const std::string error =
      ErrorOf([] { ParseSessionYaml(Regression("session_yaml", "format_is_a_map.yaml"), "session.yaml"); });
  EXPECT_NE(error.find("session.yaml:2: format: expected a single value"), std::string::npos) << error;
  EXPECT_NE(ErrorOf([] {
              ParseSessionYaml("imu: {file: [a, b]}\n", "session.yaml");
            }).find("imu.file: expected a single value"),
            std::string::npos);
  EXPECT_NE(ErrorOf([] { ParseSessionYaml("[a]: 1\n", "session.yaml"); }).find("a key must be a plain name"),
            std::string::npos);
}

// Config files with a map or a list where a section or key name belongs: yaml-cpp's bad-conversion
// exception escaped the loader (found reading the code beside the session.yaml crash).
TEST(FuzzRegressionTest, ConfigMapWhereANameBelongsIsAConfigError) {
  for (const auto& [file, expected] :
       {std::pair<std::string, std::string>{"section_name_is_a_map.yaml", "config.yaml:1: a section name is a map"},
        {"key_is_a_list.yaml", "config.yaml:2: a key of section 'decode' is a map or a list"}}) {
    DecodeOptions decode;  // one real section: the fault was in the loader, whatever the sections
    ConfigLoader loader({MakeSection("decode", "", &decode)});
    const std::string text = Regression("config_yaml", file);  // a structured binding is not captured (C++17)
    const std::string error = ErrorOf([&] { loader.ApplyText(text, "config.yaml"); });
    EXPECT_NE(error.find(expected), std::string::npos) << file << ": " << error;
  }
}

// Cache manifests with fields of other types than ours, a file outside the entry or no meta: json
// exceptions escaped Lookup, a huge float size was converted unchecked, "/dev/zero" was read without
// end, and meta() read a missing member. Each is now a damaged entry (a miss), like any other.
TEST(FuzzRegressionTest, MalformedCacheManifestsAreDamagedEntries) {
  test::TempDir dir;
  Logger log(LogLevel::kQuiet);
  const Cache cache(dir / "cache", &log);
  const Digest key = HashString("fuzz");  // the key the harness's seed names
  int count = 0;
  for (const auto& e :
       std::filesystem::directory_iterator(test::SourceDir() / "tests/fuzz/regressions/cache_manifest")) {
    const std::filesystem::path entry = cache.EntryDir("decode", key);
    CreateDirectories(entry);
    WriteFile(entry / "frame.bin", "recon fuzz cache entry\n");
    WriteFile(entry / "manifest.json", test::ReadFileOrDie(e.path()));
    bool damaged = false;
    std::optional<CacheEntry> found;
    EXPECT_NO_THROW(found = cache.Lookup("decode", key, Cache::Load::kKeepFiles, &damaged)) << e.path();
    EXPECT_FALSE(found.has_value()) << e.path();
    EXPECT_TRUE(damaged) << e.path();
    ++count;
  }
  EXPECT_EQ(count, 5);
  // The seed itself is a good entry.
  const std::filesystem::path entry = cache.EntryDir("decode", key);
  CreateDirectories(entry);
  WriteFile(entry / "frame.bin", "recon fuzz cache entry\n");
  WriteFile(entry / "manifest.json",
            test::ReadFileOrDie(test::SourceDir() / "tests/fuzz/seeds/cache_manifest/entry.json"));
  const std::optional<CacheEntry> good = cache.Lookup("decode", key);
  ASSERT_TRUE(good.has_value());
  EXPECT_EQ(good->File("frame.bin"), "recon fuzz cache entry\n");
}

// A depth EXR whose line offset table points near 2^64: the in-memory stream's bounds check wrapped
// around (pos + n) and read outside the bytes. Now (OpenEXRCore reads the scan lines) the chunk is
// refused, naming its line.
TEST(FuzzRegressionTest, ExrOffsetPastTheEndIsAnErrorNotARead) {
  cv::Mat depth;
  std::string error;
  EXPECT_FALSE(DecodeDepthExr(Regression("exr", "seek_past_the_end.exr"), &depth, &error));
  EXPECT_NE(error.find("EXR scan line 0"), std::string::npos) << error;
}

// A run-length compressed scan line that unpacks to fewer bytes than its 2056-pixel row: OpenEXR 3.1's
// C++ reader copied the row out of the short buffer and read past it (a SEGV under ASan). OpenEXRCore
// checks each chunk's unpacked size; the image is refused with the line named.
TEST(FuzzRegressionTest, ExrRunLengthLineThatUnpacksShortIsRefused) {
  cv::Mat depth;
  std::string error;
  EXPECT_FALSE(DecodeDepthExr(Regression("exr", "rle_line_unpacks_short.exr"), &depth, &error));
  EXPECT_NE(error.find("EXR scan line"), std::string::npos) << error;
}

// A config string holding YAML syntax ("a #b" for loop_closure.vocabulary) was dumped unquoted, so the
// effective config (the run folder's config.yaml, --print-config) read back as "a". Found by the
// harness's read-back check.
TEST(FuzzRegressionTest, EffectiveConfigQuotesStringsThatNeedIt) {
  struct Options {
    std::string path = "x";
    void Describe(OptionVisitor& v) { v.Field("path", &path, Any()); }
    void Check() const {}
  };
  Options first, again;
  ConfigLoader loader({MakeSection("s", "", &first)});
  loader.ApplyText("s:\n  path: \"a #b: [c\"\n", "config.yaml");
  ASSERT_EQ(first.path, "a #b: [c");
  ConfigLoader reload({MakeSection("s", "", &again)});
  reload.ApplyText(loader.EmitYaml(), "effective config");
  EXPECT_EQ(again.path, "a #b: [c") << loader.EmitYaml();
}

}  // namespace
}  // namespace recon
