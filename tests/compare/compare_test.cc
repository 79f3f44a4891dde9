// recon compare: the --fail-on grammar, reading cache-key ingredients back, the geometry measures
// of the export comparison, and comparisons of real fr1/desk runs made with the recon executable.
#include <gtest/gtest.h>
#include <octomap/OcTree.h>
#include <tiny_gltf.h>

#include <algorithm>
#include <cstring>
#include <fstream>
#include <random>

#include "pipeline/compare/compare.h"
#include "pipeline/compare/fail_rules.h"
#include "pipeline/compare/geometry_compare.h"
#include "pipeline/compare/ingredients.h"
#include "pipeline/core/error.h"
#include "tests/e2e/e2e_support.h"

namespace recon::test {
namespace {

namespace fs = std::filesystem;

// ---- --fail-on -------------------------------------------------------------------------------

// A comparison built by hand: ATE and total time per run, a changed decode, an unchanged registration.
Comparison Hand(double ate_a, double ate_b, double rate_a, double rate_b, double secs_a, double secs_b) {
  Comparison c;
  c.a.manifest = {{"seconds", secs_a}, {"metrics", {{"ate_m", {{"rmse", ate_a}}}}}};
  c.b.manifest = {{"seconds", secs_b}, {"metrics", {{"ate_m", {{"rmse", ate_b}}}}}};
  StageComparison decode;
  decode.name = "decode";
  decode.status = "different";
  StageComparison reg;
  reg.name = "registration";
  reg.status = "identical";
  reg.seconds_a = 1.0;
  reg.seconds_b = 2.0;
  reg.values = {{"success_rate_a", rate_a}, {"success_rate_b", rate_b}};
  c.stages = {decode, reg};
  return c;
}

bool Fires(const std::string& rule, const Comparison& c) {
  const auto outcomes = EvaluateFailRules(ParseFailRules(rule), c);
  EXPECT_EQ(outcomes.size(), 1u);
  return outcomes.at(0).fired;
}

TEST(FailRulesTest, ParsesTheDocumentedForms) {
  const auto rules = ParseFailRules("ate_increase>10%, ate>0.05,success_rate<0.95 ,time_ratio.registration>=1.5,"
                                    "stage_changed=decode,stage_changed != any");
  ASSERT_EQ(rules.size(), 6u);
  EXPECT_EQ(rules[0].metric, "ate_increase");
  EXPECT_EQ(rules[0].op, RuleOp::kGreater);
  EXPECT_DOUBLE_EQ(rules[0].value, 10.0);
  EXPECT_TRUE(rules[0].percent);
  EXPECT_EQ(rules[1].metric, "ate");
  EXPECT_DOUBLE_EQ(rules[1].value, 0.05);
  EXPECT_FALSE(rules[1].percent);
  EXPECT_EQ(rules[2].op, RuleOp::kLess);
  EXPECT_EQ(rules[3].metric, "time_ratio");
  EXPECT_EQ(rules[3].qualifier, "registration");
  EXPECT_EQ(rules[3].op, RuleOp::kGreaterEqual);
  EXPECT_EQ(rules[4].name, "decode");
  EXPECT_EQ(rules[4].op, RuleOp::kEqual);
  EXPECT_EQ(rules[5].op, RuleOp::kNotEqual);
  EXPECT_EQ(rules[5].name, "any");
}

TEST(FailRulesTest, BadRulesAreUsageErrorsNamingTheRule) {
  for (const std::string bad : {"", "ate", "ate>", "ate>>1", "bogus>1", "ate>abc", "ate>5%", "stage_changed>decode",
                                "stage_changed=", "ate.registration>1", "time_ratio.>1", "ate>1,", "ate=>1"}) {
    try {
      ParseFailRules(bad);
      ADD_FAILURE() << "accepted: " << bad;
    } catch (const UsageError& e) {
      EXPECT_EQ(e.code(), ExitCode::kUsage);
      const std::string named = bad.find(',') == std::string::npos ? "'" + bad + "'" : "''";
      EXPECT_NE(std::string(e.what()).find("--fail-on " + named), std::string::npos) << e.what();
    }
  }
}

TEST(FailRulesTest, PercentIsAShareOfAForIncreasesAndAFractionForRates) {
  EXPECT_TRUE(Fires("ate_increase>10%", Hand(0.010, 0.0115, 1, 1, 10, 10)));   // +15 %
  EXPECT_FALSE(Fires("ate_increase>10%", Hand(0.010, 0.0105, 1, 1, 10, 10)));  // +5 %
  EXPECT_TRUE(Fires("ate_increase>0.001", Hand(0.010, 0.0115, 1, 1, 10, 10)));
  EXPECT_FALSE(Fires("ate_increase>0.002", Hand(0.010, 0.0115, 1, 1, 10, 10)));
  // The other direction: an improvement of more than 10 %.
  EXPECT_TRUE(Fires("ate_increase<-10%", Hand(0.010, 0.008, 1, 1, 10, 10)));
  EXPECT_FALSE(Fires("ate_increase<-10%", Hand(0.010, 0.0115, 1, 1, 10, 10)));
  EXPECT_TRUE(Fires("success_rate<95%", Hand(0.01, 0.01, 1.0, 0.94, 10, 10)));
  EXPECT_FALSE(Fires("success_rate<0.95", Hand(0.01, 0.01, 1.0, 0.96, 10, 10)));
  EXPECT_TRUE(Fires("success_rate_drop>=5%", Hand(0.01, 0.01, 1.0, 0.95, 10, 10)));
}

TEST(FailRulesTest, ThresholdsTimesAndStages) {
  const Comparison c = Hand(0.010, 0.0115, 1, 1, 10, 16);
  EXPECT_TRUE(Fires("ate>0.011", c));
  EXPECT_FALSE(Fires("ate<0.011", c));
  EXPECT_TRUE(Fires("ate<=0.0115", c));
  EXPECT_TRUE(Fires("time_ratio>1.5", c));
  EXPECT_FALSE(Fires("time_ratio>1.5", Hand(0.01, 0.01, 1, 1, 10, 14)));
  EXPECT_TRUE(Fires("time_ratio>150%", c));
  EXPECT_TRUE(Fires("time_ratio.registration>1.5", c));
  EXPECT_TRUE(Fires("stage_changed=decode", c));
  EXPECT_FALSE(Fires("stage_changed=registration", c));
  EXPECT_TRUE(Fires("stage_changed!=registration", c));
  EXPECT_TRUE(Fires("stage_changed=any", c));
  EXPECT_TRUE(Fires("stages_changed>=1", c));
  EXPECT_THROW(EvaluateFailRules(ParseFailRules("stage_changed=export"), c), UsageError);
  EXPECT_THROW(EvaluateFailRules(ParseFailRules("time_ratio.bogus>1"), c), UsageError);
  // A metric the comparison lacks is reported, not fired.
  const auto missing = EvaluateFailRules(ParseFailRules("chamfer>0.01"), c);
  EXPECT_FALSE(missing.at(0).evaluated);
  EXPECT_FALSE(missing.at(0).fired);
}

// ---- ingredients -----------------------------------------------------------------------------

TEST(IngredientsTest, CanonicalOptionsParseBackBySection) {
  const auto m = ParseCanonicalOptions(
      "a=1;b=0.050000000000000003;c=\"x;y|z\";d=[0.040000000000000001,0.02];|ratio=0.80000000000000004;",
      {"registration", "matching"}, "registration");
  const std::map<std::string, std::string> expected = {{"registration.a", "1"},
                                                       {"registration.b", "0.05"},
                                                       {"registration.c", "x;y|z"},
                                                       {"registration.d", "[0.04,0.02]"},
                                                       {"matching.ratio", "0.8"}};
  EXPECT_EQ(m, expected);
  const auto fallback = ParseCanonicalOptions("a=1;|b=2;", {"only_one"}, "stage");
  EXPECT_EQ(fallback.count("stage.a"), 1u);
  EXPECT_EQ(fallback.count("stage#1.b"), 1u);
}

TEST(IngredientsTest, NamesOptionsUpstreamInputsVersionsAndFiles) {
  const nlohmann::json a = {{"options", "kernel=5;mode=\"peaks\";"}, {"inputs", {{"decode", "k1"}}}, {"stage_version", 1}};
  const nlohmann::json b = {{"options", "kernel=7;mode=\"peaks\";"}, {"inputs", {{"decode", "k2"}}}, {"stage_version", 2}};
  const IngredientDiff d = DiffIngredients(a, b, "depth_filter", {"depth_filter"}, {{"k2", "decode"}});
  const std::vector<std::string> expected = {"stage version 1 -> 2", "depth_filter.kernel: 5 -> 7",
                                             "inputs changed upstream (decode): decode"};
  EXPECT_EQ(d.reasons, expected);
  const nlohmann::json fa = {{"inputs", {{"rgb", "h1"}, {"depth", "h2"}}}};
  const nlohmann::json fb = {{"inputs", {{"rgb", "h3"}, {"depth", "h2"}}}};
  const IngredientDiff f = DiffIngredients(fa, fb, "decode", {"decode"}, {});
  ASSERT_EQ(f.reasons.size(), 1u);
  EXPECT_EQ(f.reasons[0], "input files differ (content): rgb");
}

// ---- geometry --------------------------------------------------------------------------------

TEST(GeometryTest, KdTreeNearestDistancesMatchBruteForce) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  std::vector<Eigen::Vector3f> a(500), b(2000);
  for (auto& p : a) p = {u(rng), u(rng), u(rng)};
  for (auto& p : b) p = {u(rng), 0.2f * u(rng), u(rng)};
  double sum = 0, max = 0;
  for (const auto& p : a) {
    double best = 1e9;
    for (const auto& q : b) best = std::min(best, static_cast<double>((p - q).norm()));
    sum += best;
    max = std::max(max, best);
  }
  const DistanceStats s = NearestDistances(a, b);
  EXPECT_EQ(s.count, a.size());
  EXPECT_NEAR(s.mean, sum / a.size(), 1e-6);
  EXPECT_NEAR(s.max, max, 1e-6);
  EXPECT_LE(s.p95, s.max);
}

// A square grid of (n+1)^2 vertices and 2 n^2 triangles in the plane z, spacing `step`, as .glb.
void WriteGridGlb(const fs::path& file, int n, float step, float z) {
  std::vector<float> pos;
  std::vector<uint32_t> idx;
  for (int y = 0; y <= n; ++y)
    for (int x = 0; x <= n; ++x) pos.insert(pos.end(), {x * step, y * step, z});
  for (int y = 0; y < n; ++y)
    for (int x = 0; x < n; ++x) {
      const uint32_t v = static_cast<uint32_t>(y * (n + 1) + x), w = static_cast<uint32_t>(n + 1);
      idx.insert(idx.end(), {v, v + 1, v + w, v + 1, v + w + 1, v + w});
    }
  tinygltf::Model m;
  tinygltf::Buffer buffer;
  buffer.data.resize(pos.size() * 4 + idx.size() * 4);
  std::memcpy(buffer.data.data(), pos.data(), pos.size() * 4);
  std::memcpy(buffer.data.data() + pos.size() * 4, idx.data(), idx.size() * 4);
  m.buffers.push_back(buffer);
  tinygltf::BufferView vp, vi;
  vp.buffer = vi.buffer = 0;
  vp.byteLength = pos.size() * 4;
  vi.byteOffset = pos.size() * 4;
  vi.byteLength = idx.size() * 4;
  vp.target = TINYGLTF_TARGET_ARRAY_BUFFER;
  vi.target = TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER;
  m.bufferViews = {vp, vi};
  tinygltf::Accessor ap, ai;
  ap.bufferView = 0;
  ap.componentType = TINYGLTF_COMPONENT_TYPE_FLOAT;
  ap.count = pos.size() / 3;
  ap.type = TINYGLTF_TYPE_VEC3;
  ai.bufferView = 1;
  ai.componentType = TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT;
  ai.count = idx.size();
  ai.type = TINYGLTF_TYPE_SCALAR;
  m.accessors = {ap, ai};
  tinygltf::Primitive prim;
  prim.attributes["POSITION"] = 0;
  prim.indices = 1;
  prim.mode = TINYGLTF_MODE_TRIANGLES;
  tinygltf::Mesh mesh;
  mesh.primitives.push_back(prim);
  m.meshes.push_back(mesh);
  tinygltf::Node node;
  node.mesh = 0;
  m.nodes.push_back(node);
  tinygltf::Scene scene;
  scene.nodes.push_back(0);
  m.scenes.push_back(scene);
  m.defaultScene = 0;
  m.asset.version = "2.0";
  tinygltf::TinyGLTF writer;
  ASSERT_TRUE(writer.WriteGltfSceneToFile(&m, file.string(), true, true, false, true));
}

// Occupied voxels x in [x0, x1), y in [0, 10), z in [0, 2) (2 thick, so that the tree prunes).
void WriteSlabBt(const fs::path& file, int x0, int x1, double res) {
  octomap::OcTree tree(res);
  for (int x = x0; x < x1; ++x)
    for (int y = 0; y < 10; ++y)
      for (int z = 0; z < 2; ++z)
        tree.updateNode(octomap::point3d(static_cast<float>((x + 0.5) * res), static_cast<float>((y + 0.5) * res),
                                         static_cast<float>((z + 0.5) * res)),
                        true);
  ASSERT_TRUE(tree.writeBinary(file.string()));
}

TEST(GeometryTest, ExportFilesAreComparedThroughTheHook) {
  TempDir dir("recon-compare");
  for (const char* run : {"a", "b"}) {
    fs::create_directories(dir / run);
    std::ofstream(dir / run / "run.json") << nlohmann::json{{"run", run}, {"stages", nlohmann::json::array()}}.dump();
  }
  WriteGridGlb(dir / "a" / "mesh.glb", 10, 0.01f, 0.0f);
  WriteGridGlb(dir / "b" / "mesh.glb", 10, 0.01f, 0.01f);
  WriteSlabBt(dir / "a" / "map.bt", 0, 10, 0.05);
  WriteSlabBt(dir / "b" / "map.bt", 4, 14, 0.05);

  MeshVertices mesh;
  std::string error;
  ASSERT_TRUE(LoadGltfVertices(dir / "a" / "mesh.glb", &mesh, &error)) << error;
  EXPECT_EQ(mesh.vertices.size(), 121u);
  EXPECT_EQ(mesh.triangles, 200u);
  OccupiedVoxels vox;
  ASSERT_TRUE(LoadOccupiedVoxels(dir / "a" / "map.bt", &vox, &error)) << error;
  EXPECT_EQ(vox.centres.size(), 200u) << "pruned leaves expand to their voxels";

  Logger log(LogLevel::kError);
  const Comparison c = CompareRuns(dir / "a", dir / "b", CompareOptions{}, &log);
  const StageComparison* e = c.Stage("export");
  ASSERT_NE(e, nullptr);
  EXPECT_EQ(e->status, "no stage record");
  EXPECT_NEAR(e->values.at("chamfer_ab_mean_m").get<double>(), 0.01, 1e-6);
  EXPECT_NEAR(e->values.at("chamfer_ba_p95_m").get<double>(), 0.01, 1e-6);
  EXPECT_NEAR(e->values.at("octomap_iou").get<double>(), 120.0 / 280.0, 1e-9);
  EXPECT_TRUE(Fires("octomap_iou<50%", c));
  EXPECT_FALSE(Fires("chamfer>0.02", c));
}

// ---- real runs -------------------------------------------------------------------------------

void RunDesk(const fs::path& work, const std::string& name, const std::vector<std::string>& extra = {}) {
  std::vector<std::string> args = {"run", DeskSession().string(), "--work", work.string(), "--name", name, "-q"};
  args.insert(args.end(), extra.begin(), extra.end());
  const CommandResult r = Recon(args);
  ASSERT_EQ(r.exit_code, 0) << r.err;
}

TEST(CompareRunsTest, ARunComparedWithItselfHasNoDifferences) {
  TempDir work("recon-compare");
  ASSERT_NO_FATAL_FAILURE(RunDesk(work.path(), "a"));
  Logger log(LogLevel::kError);
  const fs::path a = work / "runs/a";
  const Comparison c = CompareRuns(a, a, CompareOptions{}, &log);
  EXPECT_TRUE(c.Identical());
  EXPECT_FALSE(c.divergence.has_value());
  EXPECT_TRUE(c.config_diff.empty());
  EXPECT_GE(c.stages.size(), 8u);
  for (const StageComparison& s : c.stages) EXPECT_EQ(s.status, "identical") << s.name;
  EXPECT_NE(FormatComparison(c).find("result: identical"), std::string::npos);
  const CommandResult cli = Recon({"compare", a.string(), a.string(), "--fail-on", "stage_changed=any,stages_changed>0"});
  EXPECT_EQ(cli.exit_code, 0) << cli.err;
  EXPECT_NE(cli.out.find("first difference: none"), std::string::npos) << cli.out;
}

TEST(CompareRunsTest, AFilterKernelChangeNamesDepthFilterAndTheOption) {
  TempDir work_a("recon-compare"), work_b("recon-compare");
  ASSERT_NO_FATAL_FAILURE(RunDesk(work_a.path(), "a"));
  ASSERT_NO_FATAL_FAILURE(RunDesk(work_b.path(), "b", {"--set", "depth_filter.kernel=7"}));
  const fs::path a = work_a / "runs/a", b = work_b / "runs/b";
  Logger log(LogLevel::kError);
  const Comparison c = CompareRuns(a, b, CompareOptions{}, &log);
  ASSERT_TRUE(c.divergence.has_value());
  EXPECT_EQ(c.divergence->stage, "depth_filter");
  EXPECT_EQ(c.divergence->item, "frame 0");
  EXPECT_EQ(c.divergence->reasons, std::vector<std::string>{"depth_filter.kernel: 5 -> 7"});
  ASSERT_EQ(c.config_diff.size(), 1u);
  EXPECT_EQ(c.config_diff[0].label, "depth_filter.kernel");
  EXPECT_TRUE(c.Stage("decode")->identical());
  const StageComparison* df = c.Stage("depth_filter");
  EXPECT_EQ(df->status, "different");
  EXPECT_EQ(df->values.at("frames_compared").get<int>(), 9);
  EXPECT_GE(df->values.at("changed_fraction").get<double>(), 0.0);
  EXPECT_TRUE(c.Stage("registration")->values.contains("pose_diff_translation_max_m"));
  EXPECT_TRUE(c.Stage("optimisation")->values.contains("ate_b_vs_a"));

  const CommandResult text = Recon({"compare", a.string(), b.string(), "--html", (work_a / "cmp.html").string()});
  EXPECT_EQ(text.exit_code, 0) << text.err;
  EXPECT_NE(text.out.find("first difference: depth_filter"), std::string::npos) << text.out;
  EXPECT_NE(text.out.find("depth_filter.kernel: 5 -> 7"), std::string::npos) << text.out;
  const std::string html = ReadFileOrDie(work_a / "cmp.html");
  EXPECT_NE(html.find("<style>"), std::string::npos);
  for (const char* external : {"http://", "https://", "<script", "<link"})
    EXPECT_EQ(html.find(external), std::string::npos) << external;
  const CommandResult json = Recon({"compare", a.string(), b.string(), "--json"});
  ASSERT_EQ(json.exit_code, 0) << json.err;
  EXPECT_EQ(nlohmann::json::parse(json.out)["first_divergence"]["stage"], "depth_filter");
  EXPECT_EQ(Recon({"compare", a.string(), b.string(), "--fail-on", "stage_changed=depth_filter"}).exit_code,
            kFailOnExitCode);
  EXPECT_EQ(Recon({"compare", a.string(), b.string(), "--fail-on", "stage_changed=decode"}).exit_code, 0);
  EXPECT_EQ(Recon({"compare", a.string(), b.string(), "--fail-on", "bogus>1"}).exit_code, 2);
  EXPECT_EQ(Recon({"compare", a.string(), (work_b / "runs/none").string()}).exit_code, 3);

  // Without B's cache the cause comes from the run manifests' configs.
  fs::remove_all(work_b / "cache");
  const Comparison nc = CompareRuns(a, b, CompareOptions{}, &log);
  ASSERT_TRUE(nc.divergence.has_value());
  EXPECT_EQ(nc.divergence->stage, "depth_filter");
  const auto& reasons = nc.divergence->reasons;
  EXPECT_NE(std::find(reasons.begin(), reasons.end(), "depth_filter.kernel: 5 -> 7"), reasons.end());
}

}  // namespace
}  // namespace recon::test
