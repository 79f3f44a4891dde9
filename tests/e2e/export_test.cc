// The export stage through the recon executable (issue: dense map and exports, "must show"): the
// mesh a run writes against the synthetic scene's true surfaces, with the pipeline's own poses, and
// per-artefact caching read from the run manifest.
#include <gtest/gtest.h>

#include <cstdio>

#include "pipeline/core/trajectory_io.h"
#include "pipeline/synth/render.h"
#include "pipeline/synth/scene.h"
#include "pipeline/synth/synth_options.h"
#include "tests/e2e/e2e_support.h"
#include "tests/support/mesh_distance.h"

namespace recon::test {
namespace {

constexpr int kFrames = 150;
constexpr int kSeed = 3;

// One synthetic session and one run serve every check below; they run as one test so that the
// session is made and run once (CTest starts each test in a process of its own).
TempDir* dir_ = nullptr;
std::filesystem::path Session() { return dir_->path() / "room"; }
std::filesystem::path Work() { return dir_->path() / "work"; }

void RunWritesEveryArtefact() {
  const auto run = RunJson(Work(), "a");
  for (const char* name : {"mesh.glb", "mesh.ply", "map.bt", "map.ot", "occupancy.png", "occupancy.yaml", "cloud.ply"}) {
    EXPECT_TRUE(run["outputs"].contains(name)) << name;
    EXPECT_GT(std::filesystem::file_size(Work() / "runs" / "a" / name), 0u) << name;
  }
  EXPECT_EQ(run["outputs"]["trajectory"], "trajectory.txt");
  const auto artefacts = StageOf(run, "export")["summary"]["artefacts"];
  for (const char* a : {"tsdf", "surface", "mesh", "octomap", "cloud"}) EXPECT_EQ(artefacts[a]["cache"], "computed") << a;
}

void AMeshOptionChangeRecomputesOnlyTheMesh() {
  const CommandResult r = Recon({"run", Session().string(), "--work", Work().string(), "--name", "mesh_only", "-q",
                                 "--set", "mesh.min_component_triangles=100"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto run = RunJson(Work(), "mesh_only");
  for (const auto& s : run["stages"]) {
    if (s["name"] == "export") continue;
    EXPECT_EQ(s["computed"], 0) << s["name"];
  }
  const auto artefacts = StageOf(run, "export")["summary"]["artefacts"];
  EXPECT_EQ(artefacts["mesh"]["cache"], "computed");
  // The clean-up option needs only the cached surface, not the volume.
  EXPECT_EQ(artefacts["surface"]["cache"], "hit");
  EXPECT_EQ(artefacts["tsdf"]["cache"], "not needed");
  EXPECT_EQ(artefacts["octomap"]["cache"], "hit");
  EXPECT_EQ(artefacts["cloud"]["cache"], "hit");
  EXPECT_EQ(StageOf(run, "export")["computed"], 1);
  const auto before = RunJson(Work(), "a");
  EXPECT_LE(artefacts["mesh"]["triangles"].get<size_t>(),
            StageOf(before, "export")["summary"]["artefacts"]["mesh"]["triangles"].get<size_t>());
  // min_weight changes the surface: marching cubes again, from the cached volume.
  const CommandResult w = Recon({"run", Session().string(), "--work", Work().string(), "--name", "surface", "-q",
                                 "--set", "mesh.min_weight=2"});
  ASSERT_EQ(w.exit_code, 0) << w.err;
  const auto surface = StageOf(RunJson(Work(), "surface"), "export")["summary"]["artefacts"];
  EXPECT_EQ(surface["surface"]["cache"], "computed");
  EXPECT_EQ(surface["tsdf"]["cache"], "hit");
  EXPECT_EQ(surface["mesh"]["cache"], "computed");
}

void TheRunsGlbPassesTheKhronosValidator() {
  const CommandResult r = RunCommand({"node", (SourceDir() / "tests/export/validator/validate.mjs").string(),
                                      (Work() / "runs" / "a" / "mesh.glb").string()});
  ASSERT_EQ(r.exit_code, 0) << r.out << r.err;  // validate.mjs: 1 = errors, 2 = not glTF / no validator
  const auto report = nlohmann::json::parse(r.out);
  EXPECT_EQ(report["issues"]["numErrors"], 0);
  EXPECT_EQ(report["issues"]["numWarnings"], 0);
  const auto run = RunJson(Work(), "a");
  const auto mesh = StageOf(run, "export")["summary"]["artefacts"]["mesh"];
  EXPECT_EQ(report["info"]["totalVertexCount"], mesh["vertices"]);
  EXPECT_EQ(report["info"]["totalTriangleCount"], mesh["triangles"]);
}

// The pipeline's world is its first camera; the scene's frame is the ground truth's. Mesh vertices are
// moved into the scene frame with the ground-truth pose of the first frame, so the figure includes
// the trajectory's drift (no alignment is fitted).
void MeshWithThePipelinesPosesAgainstTheTrueSurfaces() {
  const std::vector<StampedPose> truth = ReadTumTrajectory(Session() / "groundtruth.txt");
  ASSERT_EQ(truth.size(), static_cast<size_t>(kFrames));
  const Eigen::Isometry3d scene_from_world = truth.front().world_from_cam;
  Mesh mesh = ReadMeshPly(ReadFileOrDie(Work() / "runs" / "a" / "mesh.ply"));
  ASSERT_GT(mesh.size(), 10000u);
  for (Eigen::Vector3f& v : mesh.vertices) v = (scene_from_world * v.cast<double>()).cast<float>();

  synth::SynthOptions options;
  options.seed = kSeed;
  options.frames = kFrames;
  const synth::Scene scene = synth::Scene::Make(options.seed);
  std::vector<double> to_surface;
  for (const Eigen::Vector3f& v : mesh.vertices) to_surface.push_back(scene.DistanceToSurface(v.cast<double>()));
  // True surface samples: exact depth rendered at every 15th ground-truth pose (every 4th pixel),
  // within the TSDF's default depth range.
  const TriangleGrid grid(mesh);
  const Intrinsics K = options.Camera();
  std::vector<double> to_mesh;
  for (int i = 7; i < kFrames; i += 15) {
    cv::Mat bgr, depth, cos;
    synth::RenderFrame(scene, K, truth[static_cast<size_t>(i)].world_from_cam, &bgr, &depth, &cos);
    for (int v = 0; v < K.height; v += 4)
      for (int u = 0; u < K.width; u += 4) {
        const double z = depth.at<float>(v, u);
        if (z >= 0.1 && z <= 3.0)
          to_mesh.push_back(grid.Distance(truth[static_cast<size_t>(i)].world_from_cam * K.Backproject(u, v, z)));
      }
  }
  const DistanceStats a = Summarise(to_surface), b = Summarise(to_mesh);
  const auto run = RunJson(Work(), "a");
  std::printf("pipeline poses (ATE %.4f m): %zu triangles; mesh->surface mean %.2f mm p95 %.2f mm; surface->mesh "
              "mean %.2f mm p95 %.2f mm\n",
              run["metrics"]["ate_m"]["rmse"].get<double>(), mesh.size(), 1e3 * a.mean, 1e3 * a.p95, 1e3 * b.mean,
              1e3 * b.p95);
  ::testing::Test::RecordProperty("mesh_to_surface_mean_mm", std::to_string(1e3 * a.mean));
  ::testing::Test::RecordProperty("surface_to_mesh_mean_mm", std::to_string(1e3 * b.mean));
  // The bounds met with ground-truth poses (tests/export/tsdf_test.cc): 1 cm mean, 3 cm p95.
  EXPECT_LE(a.mean, 0.01);
  EXPECT_LE(b.mean, 0.01);
  EXPECT_LE(a.p95, 0.03);
  EXPECT_LE(b.p95, 0.03);
}

TEST(ExportTest, SyntheticRoomArtefactsCachingValidityAndAccuracy) {
  TempDir dir("recon-export");
  dir_ = &dir;
  ASSERT_EQ(Recon({"synth", Session().string(), "--frames", std::to_string(kFrames), "--seed", std::to_string(kSeed)})
                .exit_code,
            0);
  const CommandResult r = Recon({"run", Session().string(), "--work", Work().string(), "--name", "a", "-q"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  {
    SCOPED_TRACE("every artefact is written");
    RunWritesEveryArtefact();
  }
  {
    SCOPED_TRACE("the mesh.glb passes the Khronos validator");
    TheRunsGlbPassesTheKhronosValidator();
  }
  {
    SCOPED_TRACE("the mesh with the pipeline's poses against the true surfaces");
    MeshWithThePipelinesPosesAgainstTheTrueSurfaces();
  }
  {
    SCOPED_TRACE("a mesh option recomputes only the mesh");
    AMeshOptionChangeRecomputesOnlyTheMesh();
  }
  dir_ = nullptr;
}

}  // namespace
}  // namespace recon::test
