// Two sessions that share frames share cache entries (keys name the images, not their place in a
// session). A run of the whole fr3/cabinet keyframe session after a run of its second half hits the
// half's registration and loop entries; its results must be those of a run in an empty cache, with
// every edge on this session's own frame numbers.
#include <gtest/gtest.h>

#include "tests/e2e/e2e_support.h"

namespace recon::test {
namespace {

namespace fs = std::filesystem;

TEST(SharedFramesE2E, EntriesMadeByACutOfTheSessionKeepThisSessionsFrameNumbers) {
  TempDir tmp("recon-shared-frames");
  const fs::path cabinet = SourceDir() / "sample_data" / "rgbd_dataset_freiburg3_cabinet_keyframes";
  const fs::path half = tmp.path() / "half" / cabinet.filename();
  CutSession(cabinet, half, 29, 58);
  const fs::path shared = tmp.path() / "shared", fresh = tmp.path() / "fresh";
  ASSERT_EQ(Recon({"run", half.string(), "--work", shared.string(), "--name", "half", "-q"}).exit_code, 0);
  const CommandResult after = Recon({"run", cabinet.string(), "--work", shared.string(), "--name", "whole", "-q"});
  ASSERT_EQ(after.exit_code, 0) << after.err;
  const CommandResult alone = Recon({"run", cabinet.string(), "--work", fresh.string(), "--name", "whole", "-q"});
  ASSERT_EQ(alone.exit_code, 0) << alone.err;
  // The half's entries were used.
  int hits = 0;
  for (const char* stage : {"registration", "loop_closure"}) hits += StageOf(RunJson(shared, "whole"), stage)["hits"].get<int>();
  EXPECT_GT(hits, 0);
  for (const char* file : {"edges.json", "loops.json", "trajectory.txt"})
    EXPECT_EQ(ReadFileOrDie(shared / "runs/whole" / file), ReadFileOrDie(fresh / "runs/whole" / file)) << file;
}

}  // namespace
}  // namespace recon::test
