// Tests of the pose graph (g2o text, JSON) and its optimiser on synthetic graphs with exact ground
// truth: two laps of a circle with noisy odometry, correct loop closures, and injected false loops.
#include "stages/optimisation/optimiser.h"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <random>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "pipeline/core/error.h"
#include "stages/optimisation/pose_graph.h"

namespace recon {
namespace {

constexpr double kPi = 3.14159265358979323846;
using Vector6 = Eigen::Matrix<double, 6, 1>;

// T = (rho, AngleAxis(phi)): Exp(delta) to first order, which is all the residual promises.
Eigen::Isometry3d Perturbation(const Vector6& delta) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = delta.head<3>();
  const double angle = delta.tail<3>().norm();
  if (angle > 0) T.linear() = Eigen::AngleAxisd(angle, delta.tail<3>() / angle).toRotationMatrix();
  return T;
}

// (x, y, z) drawn from `u` z first; see RandomPose.
Eigen::Vector3d UniformVector(std::uniform_real_distribution<double>& u, std::mt19937_64* rng) {
  const double z = u(*rng), y = u(*rng), x = u(*rng);
  return {x, y, z};
}

Eigen::Isometry3d RandomPose(std::mt19937_64* rng, double extent) {
  std::uniform_real_distribution<double> u(-1, 1);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  // One draw per statement, last argument first (g++'s order): C++ leaves the order of evaluating a
  // call's arguments unspecified, and clang's (first to last) drew other graphs.
  const double qz = u(*rng), qy = u(*rng), qx = u(*rng), qw = u(*rng);
  T.linear() = Eigen::Quaterniond(qw, qx, qy, qz).normalized().toRotationMatrix();
  T.translation() = extent * UniformVector(u, rng);
  return T;
}

// A random symmetric positive-definite information with coupling between all six axes.
Information6 RandomInformation(std::mt19937_64* rng) {
  std::uniform_real_distribution<double> u(-1, 1);
  Information6 A;
  for (int r = 0; r < 6; ++r)
    for (int c = 0; c < 6; ++c) A(r, c) = u(*rng);
  return 100.0 * (A * A.transpose() + Information6::Identity());
}

Information6 DiagonalInformation(double sigma_t, double sigma_r) {
  Vector6 d;
  d << Eigen::Vector3d::Constant(1 / (sigma_t * sigma_t)), Eigen::Vector3d::Constant(1 / (sigma_r * sigma_r));
  return d.asDiagonal();
}

// ATE RMSE as the TUM benchmark defines it: positions after the rigid alignment (Horn / Umeyama, no
// scale) of the estimate to the truth.
double PositionRmse(const PoseGraph& graph, const std::vector<Eigen::Isometry3d>& truth) {
  Eigen::Matrix3Xd est(3, truth.size()), gt(3, truth.size());
  for (size_t k = 0; k < truth.size(); ++k) {
    est.col(static_cast<Eigen::Index>(k)) = graph.nodes[k].world_from_cam.translation();
    gt.col(static_cast<Eigen::Index>(k)) = truth[k].translation();
  }
  const Eigen::Matrix4d gt_from_est = Eigen::umeyama(est, gt, false);
  const Eigen::Matrix3Xd aligned =
      (gt_from_est.topLeftCorner<3, 3>() * est).colwise() + gt_from_est.topRightCorner<3, 1>();
  return std::sqrt((aligned - gt).colwise().squaredNorm().mean());
}

// Two laps of a circle (radius 3 m, then 3.3 m), 100 poses per lap, the camera looking along the
// path with some pitch and roll. Odometry (k, k+1) and loops are sampled from their information:
// odometry with mostly rotational noise (0.7 deg per step: ~0.4 m of drift), loops joining every
// lap_every-th pose of lap 1 to lap 2 and every chord_every-th pose to the opposite side (40 loops by
// default). The nodes start at the odometry chained from the true first pose.
struct Synthetic {
  PoseGraph graph;
  std::vector<Eigen::Isometry3d> truth;
  std::set<size_t> injected;  // indices of the false loop edges
};

struct Spec {
  double odom_sigma_t = 0.001, odom_sigma_r = 0.012;  // m, rad per step
  double loop_sigma_t = 0.002, loop_sigma_r = 0.0008;
  int lap_every = 4, chord_every = 10;
  double wrong_m[2] = {0.3, 1.5}, wrong_deg[2] = {5, 30};  // how wrong the false loops are
};

Synthetic MakeCircleGraph(uint64_t seed, int false_loops, const Spec& spec = Spec()) {
  Synthetic s;
  const int n = 200;
  for (int k = 0; k < n; ++k) {
    const double theta = 2 * kPi * (k % 100) / 100.0, radius = k < 100 ? 3.0 : 3.3;
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.translation() = Eigen::Vector3d(radius * std::cos(theta), radius * std::sin(theta), 0.2 * std::sin(2 * theta));
    T.linear() = (Eigen::AngleAxisd(theta + kPi / 2, Eigen::Vector3d::UnitZ()) *
                  Eigen::AngleAxisd(0.1 * std::sin(3 * theta), Eigen::Vector3d::UnitY()) *
                  Eigen::AngleAxisd(0.05 * std::cos(theta), Eigen::Vector3d::UnitX()))
                     .toRotationMatrix();
    s.truth.push_back(T);
  }
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  const auto measure = [&](int i, int j, double sigma_t, double sigma_r, const std::string& type) {
    Vector6 delta;
    for (int k = 0; k < 6; ++k) delta[k] = normal(rng) * (k < 3 ? sigma_t : sigma_r);
    PoseGraphEdge e;
    e.i = i, e.j = j, e.type = type;
    e.T_i_j = s.truth[i].inverse() * s.truth[j] * Perturbation(-delta);
    e.information = DiagonalInformation(sigma_t, sigma_r);
    s.graph.edges.push_back(e);
  };
  for (int k = 0; k + 1 < n; ++k) measure(k, k + 1, spec.odom_sigma_t, spec.odom_sigma_r, "odometry");
  for (int k = 0; k < 100; k += spec.lap_every) measure(k, k + 100, spec.loop_sigma_t, spec.loop_sigma_r, "loop");
  for (int k = 0; k + 50 < n; k += spec.chord_every) measure(k, k + 50, spec.loop_sigma_t, spec.loop_sigma_r, "loop");
  Eigen::Isometry3d pose = s.truth[0];
  for (int k = 0; k < n; ++k) {
    if (k > 0) pose = pose * s.graph.edges[k - 1].T_i_j;
    s.graph.nodes.push_back({k, 0.1 * k, pose, false});
  }
  // False loops: pairs at least 10 apart, measured wrong by wrong_m and wrong_deg (default 0.3..1.5 m,
  // 5..30 deg), as confident as the real ones (the kind perceptual aliasing produces).
  std::mt19937_64 bad_rng(seed ^ 0x9e3779b97f4a7c15ULL);
  std::uniform_int_distribution<int> node(0, n - 1);
  std::uniform_real_distribution<double> u(-1, 1), metres(spec.wrong_m[0], spec.wrong_m[1]),
      degrees(spec.wrong_deg[0], spec.wrong_deg[1]);
  std::set<std::pair<int, int>> pairs;
  for (const PoseGraphEdge& e : s.graph.edges) pairs.insert({e.i, e.j});
  while (static_cast<int>(s.injected.size()) < false_loops) {
    int i = node(bad_rng), j = node(bad_rng);
    if (i > j) std::swap(i, j);
    if (j - i < 10 || !pairs.insert({i, j}).second) continue;
    const Eigen::Vector3d dir = UniformVector(u, &bad_rng).normalized();
    const Eigen::Vector3d axis = UniformVector(u, &bad_rng).normalized();
    Eigen::Isometry3d wrong = Eigen::Isometry3d::Identity();
    wrong.translation() = metres(bad_rng) * dir;
    wrong.linear() = Eigen::AngleAxisd(degrees(bad_rng) * kPi / 180, axis).toRotationMatrix();
    PoseGraphEdge e;
    e.i = i, e.j = j, e.type = "loop";
    e.T_i_j = s.truth[i].inverse() * s.truth[j] * wrong;
    e.information = DiagonalInformation(spec.loop_sigma_t, spec.loop_sigma_r);
    s.injected.insert(s.graph.edges.size());
    s.graph.edges.push_back(e);
  }
  return s;
}

// --- The residual ---------------------------------------------------------------------------------

TEST(RelativePoseResidual, IsZeroAtTheTruePosesAndFirstOrderTheRightPerturbation) {
  std::mt19937_64 rng(7);
  for (int trial = 0; trial < 20; ++trial) {
    const Eigen::Isometry3d Ti = RandomPose(&rng, 5), Tj = RandomPose(&rng, 5);
    PoseGraphEdge edge;
    edge.T_i_j = Ti.inverse() * Tj;
    edge.information = RandomInformation(&rng);
    EXPECT_LT(RelativePoseResidual(Ti, Tj, edge).norm(), 1e-9) << "trial " << trial;
    // T_j = T_i T_i_j Exp(delta): r = S delta + O(|delta|^2), S^T S = information.
    Vector6 delta;
    for (int k = 0; k < 6; ++k) delta[k] = 1e-5 * std::uniform_real_distribution<double>(-1, 1)(rng);
    const Vector6 r = RelativePoseResidual(Ti, Ti * edge.T_i_j * Perturbation(delta), edge);
    EXPECT_NEAR(r.squaredNorm(), delta.dot(edge.information * delta), 1e-4 * delta.dot(edge.information * delta));
  }
}

TEST(RelativePoseResidual, AutodiffJacobianMatchesCentralDifferences) {
  std::mt19937_64 rng(11);
  // Plus on the pose manifold as documented: p + dp, q <- [cos|dtheta|, sin|dtheta| dtheta/|dtheta|] q, a
  // rotation by 2 dtheta about world axes.
  const auto plus = [](const Eigen::Isometry3d& T, const Vector6& d) {
    Eigen::Isometry3d out = T;
    out.translation() += d.head<3>();
    out.linear() = Perturbation((Vector6() << 0, 0, 0, 2 * d.tail<3>()).finished()).linear() * T.linear();
    return out;
  };
  for (int trial = 0; trial < 10; ++trial) {
    const Eigen::Isometry3d Ti = RandomPose(&rng, 3), Tj = RandomPose(&rng, 3);
    PoseGraphEdge edge;
    edge.T_i_j = Ti.inverse() * Tj * RandomPose(&rng, 0.1);  // away from the truth: r != 0
    edge.T_i_j.linear() =
        Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 2, 3).normalized()) * Ti.linear().transpose() * Tj.linear();
    edge.information = RandomInformation(&rng);
    const Eigen::Matrix<double, 6, 12> J = RelativePoseJacobian(Ti, Tj, edge);
    Eigen::Matrix<double, 6, 12> numeric;
    const double h = 1e-6;
    for (int k = 0; k < 12; ++k) {
      Vector6 d = Vector6::Zero();
      d[k % 6] = h;
      const bool on_i = k < 6;
      const Vector6 r_plus = RelativePoseResidual(on_i ? plus(Ti, d) : Ti, on_i ? Tj : plus(Tj, d), edge);
      const Vector6 r_minus = RelativePoseResidual(on_i ? plus(Ti, -d) : Ti, on_i ? Tj : plus(Tj, -d), edge);
      numeric.col(k) = (r_plus - r_minus) / (2 * h);
    }
    EXPECT_LT((J - numeric).norm(), 1e-6 * std::max(1.0, J.norm())) << "trial " << trial << "\nautodiff\n"
                                                                    << J << "\nnumeric\n"
                                                                    << numeric;
  }
}

// --- g2o and JSON ---------------------------------------------------------------------------------

PoseGraph RandomGraph(uint64_t seed) {
  std::mt19937_64 rng(seed);
  PoseGraph g;
  for (int k = 0; k < 12; ++k)
    g.nodes.push_back({3 * k + 1, 1000.123456789 + 0.033 * k, RandomPose(&rng, 20), k % 5 == 2});
  const char* types[] = {"odometry", "loop", "broken", "imu"};
  for (int k = 0; k < 20; ++k) {
    PoseGraphEdge e;
    e.i = g.nodes[k % 12].id;
    e.j = g.nodes[(k * 7 + 3) % 12].id;
    if (e.i == e.j) e.j = g.nodes[(k + 1) % 12].id;
    e.type = types[k % 4];
    e.T_i_j = RandomPose(&rng, 2);
    e.information = RandomInformation(&rng);
    g.edges.push_back(e);
  }
  return g;
}

void ExpectSameGraph(const PoseGraph& a, const PoseGraph& b) {
  ASSERT_EQ(a.nodes.size(), b.nodes.size());
  ASSERT_EQ(a.edges.size(), b.edges.size());
  for (size_t k = 0; k < a.nodes.size(); ++k) {
    EXPECT_EQ(a.nodes[k].id, b.nodes[k].id);
    EXPECT_EQ(a.nodes[k].t, b.nodes[k].t);
    EXPECT_EQ(a.nodes[k].fixed, b.nodes[k].fixed);
    EXPECT_LT((a.nodes[k].world_from_cam.matrix() - b.nodes[k].world_from_cam.matrix()).norm(), 1e-12);
  }
  for (size_t k = 0; k < a.edges.size(); ++k) {
    EXPECT_EQ(a.edges[k].i, b.edges[k].i);
    EXPECT_EQ(a.edges[k].j, b.edges[k].j);
    EXPECT_EQ(a.edges[k].type, b.edges[k].type);
    EXPECT_LT((a.edges[k].T_i_j.matrix() - b.edges[k].T_i_j.matrix()).norm(), 1e-12);
    EXPECT_LT((a.edges[k].information - b.edges[k].information).norm(), 1e-12 * a.edges[k].information.norm());
  }
}

TEST(PoseGraphIo, G2oReadsBackWhatWasWritten) {
  const PoseGraph g = RandomGraph(3);
  ExpectSameGraph(g, ReadG2o(WriteG2o(g), "graph.g2o"));
}

TEST(PoseGraphIo, JsonReadsBackWhatWasWritten) {
  const PoseGraph g = RandomGraph(4);
  const nlohmann::json j = nlohmann::json::parse(PoseGraphToJson(g).dump());
  ExpectSameGraph(g, PoseGraphFromJson(j, "graph.json"));
  EXPECT_EQ(j.at("edges").at(1).at("type"), "loop");
  EXPECT_THROW(PoseGraphFromJson(nlohmann::json::object(), "graph.json"), InputError);
}

TEST(PoseGraphIo, G2oInformationIsG2osConvention) {
  // Our identity information over (rho, phi) is diag(1, 1, 1, 4, 4, 4) over g2o's (t, vec(q)).
  const std::string plain =
      "VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1\nVERTEX_SE3:QUAT 1 1 0 0 0 0 0 1\nVERTEX_SE3:QUAT 5 2 0 0 0 0 0 1\n"
      "EDGE_SE3:QUAT 0 1 1 0 0 0 0 0 1 1 0 0 0 0 0 1 0 0 0 0 1 0 0 0 4 0 0 4 0 4\n"
      "EDGE_SE3:QUAT 0 5 2 0 0 0 0 0 1 1 0 0 0 0 0 1 0 0 0 0 1 0 0 0 4 0 0 4 0 4\n";
  const PoseGraph g = ReadG2o(plain, "plain.g2o");
  ASSERT_EQ(g.edges.size(), 2u);
  EXPECT_LT((g.edges[0].information - Information6::Identity()).norm(), 1e-15);
  EXPECT_EQ(g.edges[0].type, "odometry");  // j == i + 1 without an annotation
  EXPECT_EQ(g.edges[1].type, "loop");
  const std::string written = WriteG2o(g);
  EXPECT_NE(written.find(" 1 0 0 0 0 0 1 0 0 0 0 1 0 0 0 4 0 0 4 0 4\n"), std::string::npos) << written;
}

TEST(PoseGraphIo, MalformedG2oNamesSourceAndLine) {
  const std::string v0 = "VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1\n", v1 = "VERTEX_SE3:QUAT 1 1 0 0 0 0 0 1\n";
  const std::string info = " 1 0 0 0 0 0 1 0 0 0 0 1 0 0 0 1 0 0 1 0 1\n";
  const std::vector<std::pair<std::string, std::string>> cases = {
      {v0 + "VERTEX_SE3:QUAT 1 1 0 0 0 0 1\n", "bad.g2o:2:"},                                    // too few values
      {v0 + v1 + "EDGE_SE3:QUAT 0 1 1 0 0 0 0 0 1" + " 1 0 0\n", "bad.g2o:3:"},                  // short edge
      {v0 + "VERTEX_SE3:QUAT 1 1 0 zero 0 0 0 1\n", "bad.g2o:2:"},                               // not a number
      {v0 + "# fine\n\nVERTEX_SE3:QUAT 1 1 0 0 0 0 0 0\n", "bad.g2o:4:"},                        // zero quaternion
      {v0 + v1 + "VERTEX_XYZ 2 0 0 0\n", "bad.g2o:3:"},                                          // unknown element
      {v0 + "VERTEX_SE3:QUAT 0 1 0 0 0 0 0 1\n", "bad.g2o:2:"},                                  // duplicate vertex
      {v0 + v1 + "EDGE_SE3:QUAT 0 7 1 0 0 0 0 0 1" + info, "bad.g2o:3:"},                        // unknown vertex
      {v0 + v1 + "#recon type teleport\nEDGE_SE3:QUAT 0 1 1 0 0 0 0 0 1" + info, "bad.g2o:4:"},  // unknown type
      {v0 + v1 + "#recon type loop\n" + v1, "bad.g2o:4:"},                                       // misplaced annotation
      {v0 + v1 + "FIX 9\n", "bad.g2o:3:"},  // FIX of unknown vertex
      {v0 + "#recon t\n", "bad.g2o:2:"},    // bad annotation
  };
  for (const auto& [text, where] : cases) {
    try {
      ReadG2o(text, "bad.g2o");
      ADD_FAILURE() << "no error for:\n" << text;
    } catch (const InputError& e) {
      EXPECT_EQ(std::string(e.what()).rfind(where, 0), 0u) << e.what() << "\nfor:\n" << text;
    }
  }
}

// --- Options --------------------------------------------------------------------------------------

TEST(OptimiserOptions, CheckNamesTheField) {
  const auto check = [](OptimiserOptions o) {
    try {
      o.Check();
    } catch (const OptionError& e) {
      return e.key();
    }
    return std::string();
  };
  EXPECT_EQ(check(OptimiserOptions()), "");
  OptimiserOptions o;
  o.loss = "tukey";
  EXPECT_EQ(check(o), "loss");
  o = OptimiserOptions(), o.loss_scale = 0;
  EXPECT_EQ(check(o), "loss_scale");
  o = OptimiserOptions(), o.outlier_rejection = "dcs";
  EXPECT_EQ(check(o), "outlier_rejection");
  o = OptimiserOptions(), o.prune_rounds = 0;
  EXPECT_EQ(check(o), "prune_rounds");
  o = OptimiserOptions(), o.gravity_factors = "always";
  EXPECT_EQ(check(o), "gravity_factors");
  o = OptimiserOptions(), o.gravity_sigma_deg = 0;
  EXPECT_EQ(check(o), "gravity_sigma_deg");
  o = OptimiserOptions(), o.gravity_window = 0;
  EXPECT_EQ(check(o), "gravity_window");
  o = OptimiserOptions(), o.gravity_alignment = "assumed";
  EXPECT_EQ(check(o), "gravity_alignment");
  o = OptimiserOptions(), o.gravity_max_time_offset = -0.1;
  EXPECT_EQ(check(o), "gravity_max_time_offset");
  const auto names = FieldNames([&](OptionVisitor& v) { o.Describe(v); });
  EXPECT_EQ(names.size(), 15u);
  OptimiserOptions a, b;
  b.loss = "huber";
  EXPECT_NE(CanonicalOf(a), CanonicalOf(b));
  // imu_factors changes the graph, so it is in the key.
  OptimiserOptions c;
  c.imu_factors = true;
  EXPECT_NE(CanonicalOf(a), CanonicalOf(c));
}

// --- Optimisation ---------------------------------------------------------------------------------

TEST(OptimisePoseGraph, ConsistentChainIsLeftUnchanged) {
  std::mt19937_64 rng(5);
  PoseGraph g;
  Eigen::Isometry3d pose = RandomPose(&rng, 2);
  for (int k = 0; k < 50; ++k) {
    if (k > 0) pose = pose * RandomPose(&rng, 0.3);
    g.nodes.push_back({k, 0.1 * k, pose, false});
  }
  for (int k = 0; k + 1 < 50; ++k)
    g.edges.push_back({k, k + 1, k == 20 ? "broken" : "odometry",
                       g.nodes[k].world_from_cam.inverse() * g.nodes[k + 1].world_from_cam, RandomInformation(&rng)});
  const PoseGraph before = g;
  const OptimiserSummary s = OptimisePoseGraph(OptimiserOptions(), &g);
  ASSERT_TRUE(s.ok) << s.message;
  for (size_t k = 0; k < g.nodes.size(); ++k)
    EXPECT_LT((g.nodes[k].world_from_cam.matrix() - before.nodes[k].world_from_cam.matrix()).norm(), 1e-9) << k;
  EXPECT_TRUE(s.pruned_edges.empty());
}

TEST(OptimisePoseGraph, InvalidGraphIsReportedAndLeftAlone) {
  PoseGraph g = MakeCircleGraph(1, 0).graph;
  g.edges.push_back({0, 999, "loop", Eigen::Isometry3d::Identity(), Information6::Identity()});
  const PoseGraph before = g;
  const OptimiserSummary s = OptimisePoseGraph(OptimiserOptions(), &g);
  EXPECT_FALSE(s.ok);
  EXPECT_NE(s.message.find("999"), std::string::npos) << s.message;
  EXPECT_EQ(g.nodes[5].world_from_cam.matrix(), before.nodes[5].world_from_cam.matrix());
}

TEST(OptimisePoseGraph, LoopClosuresRemoveTheDrift) {
  for (const char* loss : {"none", "huber", "cauchy"}) {
    for (const char* mode : {"none", "switchable", "prune"}) {
      Synthetic s = MakeCircleGraph(1, 0);
      const double before = PositionRmse(s.graph, s.truth);
      OptimiserOptions o;
      o.loss = loss;
      o.outlier_rejection = mode;
      const OptimiserSummary summary = OptimisePoseGraph(o, &s.graph);
      ASSERT_TRUE(summary.ok) << summary.message;
      const double after = PositionRmse(s.graph, s.truth);
      std::printf(
          "[ loops    ] loss %-6s %-10s drift %.3f m -> ATE %.4f m, %d iterations in %d solves, %.3f s, "
          "%zu rejected\n",
          loss, mode, before, after, summary.iterations, summary.solves, summary.seconds, summary.pruned_edges.size());
      EXPECT_GT(before, 0.2);
      EXPECT_LT(after, 0.02) << loss << " " << mode;
      EXPECT_TRUE(summary.pruned_edges.empty()) << loss << " " << mode;          // no correct loop is rejected
      EXPECT_EQ(s.graph.nodes[0].world_from_cam.matrix(), s.truth[0].matrix());  // the anchor, bit-exact
      EXPECT_LT(summary.final_cost, summary.initial_cost);
    }
  }
}

TEST(OptimisePoseGraph, FixedNodesStayPut) {
  Synthetic s = MakeCircleGraph(2, 0);
  s.graph.nodes[150].fixed = true;
  s.graph.nodes[150].world_from_cam = s.truth[150];
  const OptimiserSummary summary = OptimisePoseGraph(OptimiserOptions(), &s.graph);
  ASSERT_TRUE(summary.ok) << summary.message;
  EXPECT_EQ(s.graph.nodes[150].world_from_cam.matrix(), s.truth[150].matrix());
  // With a fixed node the first one is no longer the anchor.
  EXPECT_NE(s.graph.nodes[0].world_from_cam.matrix(), s.truth[0].matrix());
  EXPECT_LT(PositionRmse(s.graph, s.truth), 0.02);
}

// Injects `count` false loops into the graphs of seeds 1..3 and checks every result against the same
// graph without them; precision and recall of the rejected edges are pooled over the seeds.
void CheckFalseLoops(const char* mode, int count, const Spec& spec, double max_ate_ratio, double min_precision,
                     double min_recall) {
  OptimiserOptions o;
  o.outlier_rejection = mode;
  size_t flagged = 0, hits = 0, injected = 0;
  for (uint64_t seed = 1; seed <= 3; ++seed) {
    Synthetic clean = MakeCircleGraph(seed, 0, spec), s = MakeCircleGraph(seed, count, spec);
    ASSERT_TRUE(OptimisePoseGraph(o, &clean.graph).ok);
    const OptimiserSummary summary = OptimisePoseGraph(o, &s.graph);
    ASSERT_TRUE(summary.ok) << summary.message;
    const double clean_ate = PositionRmse(clean.graph, clean.truth), ate = PositionRmse(s.graph, s.truth);
    for (size_t e : summary.pruned_edges) hits += s.injected.count(e);
    flagged += summary.pruned_edges.size();
    injected += s.injected.size();
    std::printf(
        "[ false    ] %-10s %2d false loops, seed %d: ATE %.4f m (clean %.4f), %zu rejected, %d iterations in "
        "%d solves, %.3f s\n",
        mode, count, static_cast<int>(seed), ate, clean_ate, summary.pruned_edges.size(), summary.iterations,
        summary.solves, summary.seconds);
    EXPECT_LE(ate, max_ate_ratio * clean_ate) << mode << " " << count << " seed " << seed;
  }
  const double precision = flagged ? static_cast<double>(hits) / flagged : 1.0;
  const double recall = static_cast<double>(hits) / injected;
  std::printf("[ false    ] %-10s %2d false loops: precision %.3f (%zu of %zu rejected), recall %.3f\n", mode, count,
              precision, hits, flagged, recall);
  EXPECT_GE(precision, min_precision) << mode << " " << count;
  EXPECT_GE(recall, min_recall) << mode << " " << count;
}

TEST(OptimisePoseGraph, FalseLoopsAreRejected) {
  for (const char* mode : {"switchable", "prune"})
    for (int count : {20, 50}) CheckFalseLoops(mode, count, Spec(), 1.2, 0.95, 1.0);
}

TEST(OptimisePoseGraph, SubtleFalseLoopsAreMostlyRejected) {
  // False loops off by 5..30 cm and 1..5 deg, comparable to the drift: the limits, not the contract.
  Spec subtle;
  subtle.wrong_m[0] = 0.05, subtle.wrong_m[1] = 0.3, subtle.wrong_deg[0] = 1, subtle.wrong_deg[1] = 5;
  for (const char* mode : {"switchable", "prune"})
    for (int count : {20, 50}) CheckFalseLoops(mode, count, subtle, 1.5, 0.95, 0.85);
}

TEST(OptimisePoseGraph, GraphsWithNothingToOptimise) {
  PoseGraph empty;
  EXPECT_TRUE(OptimisePoseGraph(OptimiserOptions(), &empty).ok);
  Synthetic s = MakeCircleGraph(1, 0);
  for (PoseGraphNode& n : s.graph.nodes) n.fixed = true;
  const PoseGraph before = s.graph;
  const OptimiserSummary summary = OptimisePoseGraph(OptimiserOptions(), &s.graph);
  EXPECT_TRUE(summary.ok) << summary.message;
  for (size_t k = 0; k < before.nodes.size(); ++k)
    EXPECT_EQ(s.graph.nodes[k].world_from_cam.matrix(), before.nodes[k].world_from_cam.matrix());
}

TEST(OptimisePoseGraph, WithoutRejectionFalseLoopsDoDamage) {
  // The control for the test above: the same graph with neither loss nor rejection is ruined.
  OptimiserOptions o;
  o.loss = "none";
  o.outlier_rejection = "none";
  Synthetic s = MakeCircleGraph(1, 20);
  ASSERT_TRUE(OptimisePoseGraph(o, &s.graph).ok);
  EXPECT_GT(PositionRmse(s.graph, s.truth), 0.1);
}

// Run-to-run determinism (the cache relies on it): with several solver threads Ceres's evaluator adds
// partial costs in a scheduled order and the poses differed in the last bits.
TEST(OptimisePoseGraph, SolvingTwiceGivesBitIdenticalResults) {
  for (const char* mode : {"switchable", "prune"}) {
    OptimiserOptions o;
    o.outlier_rejection = mode;
    Synthetic one = MakeCircleGraph(3, 20), two = one;
    const OptimiserSummary a = OptimisePoseGraph(o, &one.graph);
    const OptimiserSummary b = OptimisePoseGraph(o, &two.graph);
    ASSERT_TRUE(a.ok && b.ok);
    for (size_t k = 0; k < one.graph.nodes.size(); ++k)
      EXPECT_EQ(std::memcmp(one.graph.nodes[k].world_from_cam.data(), two.graph.nodes[k].world_from_cam.data(),
                            16 * sizeof(double)),
                0)
          << mode << " node " << k;
    EXPECT_EQ(std::memcmp(&a.final_cost, &b.final_cost, sizeof(double)), 0) << mode;
    EXPECT_EQ(a.edge_weights, b.edge_weights) << mode;
    EXPECT_EQ(a.iterations, b.iterations) << mode;
  }
}

// A gravity edge fixes roll and pitch of node j relative to node i and nothing else: a node whose
// odometry edge is tilted by 10 degrees (and weak) is turned back onto the gravity it sees, its yaw and
// position kept.
TEST(BuildGravityEdge, ConstrainsRollAndPitchOnly) {
  const Eigen::Vector3d down(0, 0, -1);  // world gravity; node 0 is the world
  Eigen::Isometry3d truth = Eigen::Isometry3d::Identity();
  truth.linear() = (Eigen::AngleAxisd(0.8, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(0.1, Eigen::Vector3d::UnitX()))
                       .toRotationMatrix();
  truth.translation() = Eigen::Vector3d(0.5, -0.2, 0.1);
  const Eigen::Vector3d g_i = down, g_j = truth.linear().transpose() * down;
  Eigen::Isometry3d tilted = truth;
  tilted.linear() = truth.linear() * Eigen::AngleAxisd(10 * M_PI / 180, Eigen::Vector3d::UnitY()).toRotationMatrix();

  const PoseGraphEdge e = BuildGravityEdge(0, 1, tilted, g_i, g_j, 3 * M_PI / 180);
  EXPECT_EQ(e.type, "gravity");
  // The measurement satisfies the constraint and keeps the translation.
  EXPECT_LT((e.T_i_j.linear() * g_j - g_i).norm(), 1e-12);
  EXPECT_EQ(e.T_i_j.translation(), tilted.translation());
  // Information: nothing on translation, nothing about g_j, 1/sigma^2 across it.
  EXPECT_EQ((e.information.topLeftCorner<3, 3>().norm()), 0);
  EXPECT_EQ((e.information.topRightCorner<3, 3>().norm()), 0);
  EXPECT_LT((e.information.bottomRightCorner<3, 3>() * g_j).norm(), 1e-9 * 1e4);
  const double w = 1 / std::pow(3 * M_PI / 180, 2);
  EXPECT_NEAR((e.information.bottomRightCorner<3, 3>().trace()), 2 * w, 1e-9 * w);

  PoseGraph g;
  g.nodes.push_back({0, 0, Eigen::Isometry3d::Identity(), true});
  g.nodes.push_back({1, 1, tilted, false});
  Information6 weak = Information6::Identity();
  weak.topLeftCorner<3, 3>() *= 1e4;  // position well known, rotation barely (sigma 1 rad)
  g.edges.push_back({0, 1, "broken", tilted, weak});
  g.edges.push_back(e);
  ASSERT_TRUE(ValidatePoseGraph(g).empty()) << ValidatePoseGraph(g);
  const OptimiserSummary s = OptimisePoseGraph(OptimiserOptions(), &g);
  ASSERT_TRUE(s.ok) << s.message;
  const Eigen::Matrix3d R = g.nodes[1].world_from_cam.linear();
  const double tilt_deg = std::acos(std::clamp((R.transpose() * down).dot(g_j), -1.0, 1.0)) * 180 / M_PI;
  EXPECT_LT(tilt_deg, 0.5) << "was 10 degrees";
  // The rotation about gravity is the odometry's: the heading of the camera's x axis is unchanged.
  const auto heading = [&](const Eigen::Matrix3d& M) { return std::atan2((M * Eigen::Vector3d::UnitX()).y(), (M * Eigen::Vector3d::UnitX()).x()); };
  EXPECT_NEAR(heading(R), heading(tilted.linear()), 2 * M_PI / 180);
  EXPECT_LT((g.nodes[1].world_from_cam.translation() - tilted.translation()).norm(), 1e-6);
}

}  // namespace
}  // namespace recon
