// The run manifest module (pipeline/manifest): the run.json files the pipeline writes read into the
// typed RunManifest and write back byte for byte (a complete run, one stopped after decode, one
// without ground truth, failed attempts); older files lacking newer fields read without error; a
// field of the wrong type is an InputError naming the file and the key.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cstdlib>
#include <fstream>
#include <stdexcept>

#include "pipeline/core/error.h"
#include "pipeline/manifest/run_layout.h"
#include "pipeline/manifest/run_manifest.h"
#include "pipeline/run/run_manifest.h"
#include "tests/e2e/e2e_support.h"

namespace recon::test {
namespace {

namespace fs = std::filesystem;

// Runs of the desk sample made once for the suite, in one work directory (later runs hit the cache).
class WrittenManifestTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir("recon-manifest");
    Run("complete", DeskSession(), {});
    Run("decode_only", DeskSession(), {"--until", "decode"});
    // The session without its ground truth: no metrics, no eval output, "groundtruth": null.
    const fs::path no_gt = dir_->path() / "rgbd_dataset_freiburg1_desk_no_gt";
    CopyTree(DeskSession(), no_gt);
    fs::remove(no_gt / "groundtruth.txt");
    Run("no_groundtruth", no_gt, {"--until", "optimisation"});
    // Failed attempts: in registration (a write failure injected; session and frames are recorded)
    // and in decode (a truncated depth image; nothing after the error is).
    ::setenv("RECON_INJECT_WRITE_FAILURE", "registration", 1);
    RunFailing("failed_registration", DeskSession(), {"--force", "registration"}, 4);
    ::unsetenv("RECON_INJECT_WRITE_FAILURE");
    const fs::path truncated = dir_->path() / "rgbd_dataset_freiburg1_desk_truncated";
    CopyTree(DeskSession(), truncated);
    fs::path depth;
    for (const auto& e : fs::directory_iterator(truncated / "depth")) depth = std::max(depth, e.path());
    fs::resize_file(depth, fs::file_size(depth) / 2);
    RunFailing("failed_decode", truncated, {}, 3);
  }
  static void TearDownTestSuite() { delete dir_; }

  static fs::path Work() { return dir_->path() / "work"; }
  static fs::path RunDir(const std::string& name) { return Work() / "runs" / name; }
  static fs::path FailedFile(const std::string& name) { return FailedRunDir(RunDir(name)) / kFailedManifestName; }

  static void Run(const std::string& name, const fs::path& session, const std::vector<std::string>& extra) {
    std::vector<std::string> args = {"run", session.string(), "--work", Work().string(), "--name", name, "-q"};
    args.insert(args.end(), extra.begin(), extra.end());
    const CommandResult r = Recon(args);
    ASSERT_EQ(r.exit_code, 0) << name << ": " << r.err;
  }

  // A run that fails with exit code `code` and leaves its record in runs/NAME.failed.
  static void RunFailing(const std::string& name, const fs::path& session, const std::vector<std::string>& extra,
                         int code) {
    std::vector<std::string> args = {"run", session.string(), "--work", Work().string(), "--name", name, "-q"};
    args.insert(args.end(), extra.begin(), extra.end());
    const CommandResult r = Recon(args);
    ASSERT_EQ(r.exit_code, code) << name << ": " << r.err;
    ASSERT_TRUE(fs::exists(FailedFile(name))) << r.err;
  }

  // The file's bytes, the bytes ToJson(RunManifestFromJson(...)) gives, and those WriteRunManifest
  // writes, all equal.
  static void ExpectWrittenBack(const fs::path& file, bool failed) {
    SCOPED_TRACE(file.string());
    const std::string text = ReadFileOrDie(file);
    const nlohmann::json j = nlohmann::json::parse(text);
    const RunManifest m = RunManifestFromJson(j, file.string());
    EXPECT_EQ(ToJson(m).dump(1), j.dump(1));
    EXPECT_EQ(j.dump(1) + "\n", text) << "the pipeline writes dump(1) and a newline";
    const fs::path out = dir_->path() / "rewritten" / file.parent_path().filename();
    if (failed) {
      WriteFailedRunManifest(out, m);
      EXPECT_EQ(ReadFileOrDie(out / kFailedManifestName), text);
    } else {
      WriteRunManifest(out, m);
      EXPECT_EQ(ReadFileOrDie(out / kRunManifestName), text);
    }
    EXPECT_EQ(ReadManifestFile(file).json, j);
  }

  static TempDir* dir_;
};
TempDir* WrittenManifestTest::dir_ = nullptr;

TEST_F(WrittenManifestTest, CompleteRunIsWrittenBackByteForByte) {
  ExpectWrittenBack(RunDir("complete") / kRunManifestName, false);
  const RunManifest m = ReadRunManifest(RunDir("complete"));
  EXPECT_EQ(m.format_version, 1);
  EXPECT_EQ(m.run, "complete");
  EXPECT_EQ(m.status, "ok");
  EXPECT_EQ(m.until, "");
  EXPECT_FALSE(m.error.has_value());
  EXPECT_EQ(m.frames_used, std::optional<size_t>(9));
  ASSERT_TRUE(m.skipped_frames.has_value());
  EXPECT_TRUE(m.skipped_frames->empty());
  EXPECT_GT(m.threads, 0);
  EXPECT_GT(m.seconds, 0.0);
  EXPECT_EQ(m.started.size(), 20u) << m.started;  // 2024-05-01T12:00:00Z
  EXPECT_EQ(fs::path(m.work_dir), fs::absolute(Work()).lexically_normal());
  std::vector<std::string> names;
  for (const StageRecord& s : m.stages) names.push_back(s.name);
  EXPECT_EQ(names, (std::vector<std::string>{"decode", "depth_filter", "features", "features_3d", "registration",
                                             "vocabulary", "loop_closure", "optimisation", "ba", "export"}));
  ASSERT_NE(m.Stage("decode"), nullptr);
  EXPECT_EQ(m.Stage("decode")->items, 9u);
  EXPECT_EQ(m.Stage("decode")->keys.size(), 9u);
  EXPECT_EQ(m.Stage("decode")->labels.size(), 9u);
  EXPECT_FALSE(m.Stage("decode")->digest.empty());
  EXPECT_EQ(m.Stage("no_such_stage"), nullptr);
  EXPECT_EQ(m.outputs.at("trajectory"), "trajectory.txt");
  EXPECT_EQ(m.outputs.at("timings"), "timings.json");
  EXPECT_EQ(m.outputs.at("eval"), "eval.json");
  EXPECT_TRUE(m.metrics.is_object() && m.metrics.contains("ate_m"));
  EXPECT_TRUE(m.metrics_odometry.is_object());
  EXPECT_TRUE(m.session.is_object() && m.session["groundtruth"].is_string());
  EXPECT_TRUE(m.config.is_object());
  EXPECT_TRUE(m.stage_sections.is_object());
  EXPECT_FALSE(ToJson(m).contains("format_version")) << "format 1 is implicit";
}

TEST_F(WrittenManifestTest, RunStoppedAfterDecodeIsWrittenBackByteForByte) {
  ExpectWrittenBack(RunDir("decode_only") / kRunManifestName, false);
  const RunManifest m = ReadRunManifest(RunDir("decode_only"));
  EXPECT_EQ(m.until, "decode");
  ASSERT_EQ(m.stages.size(), 1u);
  EXPECT_EQ(m.stages[0].name, "decode");
  EXPECT_TRUE(m.metrics.is_null());
  EXPECT_EQ(m.outputs, (std::map<std::string, std::string>{{"timings", "timings.json"}}));
}

TEST_F(WrittenManifestTest, RunWithoutGroundTruthIsWrittenBackByteForByte) {
  ExpectWrittenBack(RunDir("no_groundtruth") / kRunManifestName, false);
  const RunManifest m = ReadRunManifest(RunDir("no_groundtruth"));
  EXPECT_TRUE(m.metrics.is_null());
  EXPECT_TRUE(m.metrics_odometry.is_null());
  EXPECT_TRUE(m.session["groundtruth"].is_null());
  EXPECT_EQ(m.outputs.count("eval"), 0u);
  EXPECT_EQ(m.outputs.count("pose_graph"), 1u);
}

TEST_F(WrittenManifestTest, FailedAttemptsAreWrittenBackByteForByte) {
  ExpectWrittenBack(FailedFile("failed_registration"), true);
  ExpectWrittenBack(FailedFile("failed_decode"), true);
  const ManifestFile f = ReadManifestFile(FailedFile("failed_registration"));
  EXPECT_EQ(f.manifest.status, "failed");
  ASSERT_TRUE(f.manifest.error.has_value());
  EXPECT_EQ(f.manifest.error->stage, "registration");
  EXPECT_EQ(f.manifest.error->exit_code, 4);
  EXPECT_NE(f.manifest.error->message.find("injected failure"), std::string::npos) << f.manifest.error->message;
  EXPECT_TRUE(f.manifest.frames_used.has_value());
  // Failed in decode: no session, no frames, no outputs.
  EXPECT_EQ(ReadManifestFile(FailedFile("failed_decode")).manifest.error->exit_code, 3);
  const std::optional<RunManifest> d = TryReadManifest(FailedFile("failed_decode"));
  ASSERT_TRUE(d.has_value());
  ASSERT_TRUE(d->error.has_value());
  EXPECT_EQ(d->error->stage, "decode");
  EXPECT_TRUE(d->session.is_null());
  EXPECT_FALSE(d->frames_used.has_value());
  EXPECT_FALSE(d->skipped_frames.has_value());
  EXPECT_TRUE(d->outputs.empty());
  EXPECT_TRUE(IsFailedRunDir(FailedRunDir(RunDir("failed_decode"))));
  EXPECT_FALSE(IsFailedRunDir(RunDir("complete")));
}

// The pipeline's writer (a JSON built up field by field) goes through the typed manifest; a field
// the type does not carry is refused rather than dropped.
TEST_F(WrittenManifestTest, JsonWriterGoesThroughTheTypedManifest) {
  const fs::path file = RunDir("complete") / kRunManifestName;
  nlohmann::json j = nlohmann::json::parse(ReadFileOrDie(file));
  const fs::path out = dir_->path() / "json_writer";
  WriteRunManifest(out, j);
  EXPECT_EQ(ReadFileOrDie(out / kRunManifestName), ReadFileOrDie(file));
  j["not_a_field"] = 1;
  try {
    WriteRunManifest(out / "extra", j);
    ADD_FAILURE() << "an unknown field was written";
  } catch (const std::logic_error& e) {
    EXPECT_NE(std::string(e.what()).find("\"not_a_field\""), std::string::npos) << e.what();
  }
  j.erase("not_a_field");
  j["threads"] = 2.5;
  EXPECT_THROW(WriteRunManifest(out / "wrong", j), InputError);
}

// ---- files written by hand ---------------------------------------------------------------------

class HandWrittenManifestTest : public ::testing::Test {
 protected:
  fs::path Write(const std::string& text) {
    const fs::path run = dir_.path() / "runs" / ("r" + std::to_string(++n_));
    fs::create_directories(run);
    std::ofstream(run / kRunManifestName) << text;
    return run;
  }
  // The message of the InputError that reading `text` gives ("" when none).
  std::string ErrorOf(const std::string& text) {
    const fs::path run = Write(text);
    EXPECT_FALSE(TryReadManifest(run / kRunManifestName).has_value());
    try {
      ReadRunManifest(run);
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find((run / kRunManifestName).string()), std::string::npos)
          << "the message names the file: " << e.what();
      return e.what();
    }
    ADD_FAILURE() << "no error for " << text;
    return "";
  }

  TempDir dir_{"recon-manifest-hand"};
  int n_ = 0;
};

// A run.json as the first versions wrote it: no format_version, stage_sections, work_dir,
// damaged_entries, stage summaries, timings, failures lists or error stage.
TEST_F(HandWrittenManifestTest, OldManifestReadsWithDefaults) {
  const fs::path run = Write(R"({"recon_version": "0.0.1", "run": "old", "started": "2023-01-02T03:04:05Z",
    "status": "failed", "threads": 2, "until": "", "config": {"decode": {"max_frames": 0}},
    "seconds": 1.5, "frames_used": 3,
    "stages": [{"name": "decode", "version": 1, "items": 3, "hits": 0, "computed": 3,
                "keys": ["aa", "bb", "cc"], "labels": ["0", "1", "2"], "digest": "dd"}],
    "error": {"message": "boom", "exit_code": 3}})");
  const RunManifest m = ReadRunManifest(run);
  EXPECT_EQ(m.format_version, 1);
  EXPECT_EQ(m.run, "old");
  EXPECT_EQ(m.started, "2023-01-02T03:04:05Z");
  EXPECT_EQ(m.threads, 2);
  EXPECT_DOUBLE_EQ(m.seconds, 1.5);
  EXPECT_EQ(m.frames_used, std::optional<size_t>(3));
  EXPECT_EQ(m.work_dir, "");
  EXPECT_EQ(m.damaged_entries, 0u);
  EXPECT_TRUE(m.stage_sections.is_null());
  EXPECT_TRUE(m.session.is_null());
  EXPECT_FALSE(m.skipped_frames.has_value());
  EXPECT_TRUE(m.outputs.empty());
  ASSERT_EQ(m.stages.size(), 1u);
  const StageRecord& s = m.stages[0];
  EXPECT_EQ(s.name, "decode");
  EXPECT_EQ(s.items, 3u);
  EXPECT_EQ(s.damaged, 0u);
  EXPECT_EQ(s.compute_seconds, 0.0);
  EXPECT_TRUE(s.failures.empty());
  EXPECT_EQ(s.keys, (std::vector<std::string>{"aa", "bb", "cc"}));
  ASSERT_TRUE(m.error.has_value());
  EXPECT_EQ(m.error->message, "boom");
  EXPECT_EQ(m.error->exit_code, 3);
  EXPECT_EQ(m.error->stage, "");
  // Nothing at all is an (empty) manifest too, and keys of a later recon are ignored.
  EXPECT_NO_THROW(ReadRunManifest(Write("{}")));
  EXPECT_EQ(ReadRunManifest(Write(R"({"run": "x", "added_later": [1, 2]})")).run, "x");
}

TEST_F(HandWrittenManifestTest, FormatVersionIsReadAndOnlyALaterOneIsWritten) {
  const RunManifest later = ReadRunManifest(Write(R"({"format_version": 2, "run": "x"})"));
  EXPECT_EQ(later.format_version, 2);
  EXPECT_EQ(ToJson(later).at("format_version"), 2);
  EXPECT_FALSE(ToJson(RunManifest{}).contains("format_version"));
  EXPECT_NE(ErrorOf(R"({"format_version": 0})").find("format_version"), std::string::npos);
}

TEST_F(HandWrittenManifestTest, WrongTypedFieldNamesTheFileAndTheKey) {
  auto expect_key = [&](const std::string& text, const std::string& key) {
    const std::string message = ErrorOf(text);
    EXPECT_NE(message.find(": " + key + ": expected"), std::string::npos) << message;
  };
  expect_key(R"({"status": 3})", "status");
  expect_key(R"({"threads": "two"})", "threads");
  expect_key(R"({"seconds": "1"})", "seconds");
  expect_key(R"({"frames_used": -1})", "frames_used");
  expect_key(R"({"stages": {}})", "stages");
  expect_key(R"({"stages": [{"name": "decode"}, {"name": "features", "items": "nine"}]})", "stages[1].items");
  expect_key(R"({"stages": [{"keys": ["aa", 7]}]})", "stages[0].keys[1]");
  expect_key(R"({"stages": [{"failures": [{"item": 1.5}]}]})", "stages[0].failures[0].item");
  expect_key(R"({"stages": [3]})", "stages[0]");
  expect_key(R"({"outputs": {"mesh": 1}})", "outputs.mesh");
  expect_key(R"({"error": {"exit_code": "3"}})", "error.exit_code");
  expect_key(R"({"skipped_frames": [{"frame": 2}]})", "skipped_frames[0].frame");
  expect_key(R"({"metrics": [1]})", "metrics");
  expect_key(R"({"session": null})", "session");
  EXPECT_NE(ErrorOf(R"({"stages": [{"items": "nine"}]})").find("expected a non-negative integer, found \"nine\""),
            std::string::npos);
}

TEST_F(HandWrittenManifestTest, UnreadableFilesAreInputErrors) {
  // Not JSON, or not an object: ManifestSyntaxError, with the parser's message when there is one.
  for (const char* text : {"{\"run\": ", "[1, 2]"}) {
    const fs::path run = Write(text);
    try {
      ReadRunManifest(run);
      ADD_FAILURE() << text;
    } catch (const ManifestSyntaxError& e) {
      EXPECT_EQ(std::string(e.what()), (run / kRunManifestName).string() + ": not a valid run manifest (JSON)");
      EXPECT_EQ(e.parse_error().empty(), text[0] == '[') << e.parse_error();
    }
    EXPECT_FALSE(TryReadManifest(run / kRunManifestName).has_value());
  }
  const fs::path missing = dir_.path() / "nothing";
  EXPECT_THROW(ReadRunManifest(missing), InputError);
  EXPECT_FALSE(TryReadManifest(missing / kRunManifestName).has_value());
  try {
    ReadRunManifest(missing);
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find((missing / kRunManifestName).string()), std::string::npos) << e.what();
  }
}

TEST(RunLayoutTest, FailedRunDirIsBesideTheRunFolder) {
  EXPECT_EQ(FailedRunDir("w/runs/r"), fs::path("w/runs/r.failed"));
  EXPECT_EQ(FailedRunDir("w/runs/r/"), fs::path("w/runs/r.failed"));
}

}  // namespace
}  // namespace recon::test
