// IMU fusion through the recon executable (issue 8, "must show"): a vision blackout bridged by the
// IMU, the catastrophic-failure rate with and without fusion over random synthetic sessions, and what
// fusion means on the TUM sequences (no IMU there).
#include <gtest/gtest.h>

#include <fmt/format.h>

#include <algorithm>
#include <cstdio>
#include <map>
#include <optional>
#include <cmath>
#include <random>

#include "pipeline/core/edge.h"
#include "pipeline/core/fs.h"
#include "pipeline/core/trajectory_io.h"
#include "tests/e2e/e2e_support.h"
#include "tests/e2e/tum_modes.h"

namespace recon::test {
namespace {

// Catastrophic failure (DESIGN.md "Targets"): ATE above this, or tracking lost.
constexpr double kCatastrophicAte = 0.1;
// Vision only: no fusion and no IMU prediction either (the constant-velocity model bridges failures).
const std::vector<std::string> kVisionOnly = {"registration.fusion=none", "registration.prediction=motion"};

struct RunOutcome {
  bool ran = false;         // exit code 0 and a run.json with metrics
  double ate = 0;           // m, ATE RMSE of the final trajectory
  double ate_odometry = 0;  // m, of the odometry chain
  size_t poses = 0;         // lines of trajectory.txt
  nlohmann::json run;
  std::string err;
};

// Runs the pipeline up to the optimisation (no export: it does not change the trajectory).
RunOutcome RunSession(const std::filesystem::path& session, const std::filesystem::path& work, const std::string& name,
                      const std::vector<std::string>& sets) {
  std::vector<std::string> args = {"run",  session.string(), "--work", work.string(), "--name", name,
                                   "--until", "optimisation", "-q"};
  for (const std::string& s : sets) {
    args.push_back("--set");
    args.push_back(s);
  }
  RunOutcome out;
  const CommandResult r = Recon(args);
  out.err = r.err;
  if (r.exit_code != 0) return out;
  out.run = RunJson(work, name);
  // A trajectory that cannot be evaluated (no metrics, or a non-finite ATE: poses lost) is tracking lost.
  if (!out.run.contains("metrics") || !out.run["metrics"]["ate_m"]["rmse"].is_number()) return out;
  out.ran = true;
  out.ate = out.run["metrics"]["ate_m"]["rmse"].get<double>();
  const nlohmann::json odometry = out.run.value("metrics_odometry", out.run["metrics"]);
  out.ate_odometry = odometry["ate_m"]["rmse"].is_number() ? odometry["ate_m"]["rmse"].get<double>() : out.ate;
  out.poses = Lines(ReadFileOrDie(work / "runs" / name / "trajectory.txt")).size() - 1;  // minus the header
  return out;
}

// Tracking lost: the run failed, or a frame that was written has no pose.
bool Catastrophic(const RunOutcome& r, size_t frames_written) {
  return !r.ran || r.poses < frames_written || r.ate > kCatastrophicAte;
}

std::vector<Edge> Edges(const std::filesystem::path& work, const std::string& name) {
  std::vector<Edge> out;
  for (const auto& j : nlohmann::json::parse(ReadFileOrDie(work / "runs" / name / "edges.json")))
    out.push_back(EdgeFromJson(j));
  return out;
}

// Frames the session lists (rgb.txt without its comment lines).
size_t FramesWritten(const std::filesystem::path& session) {
  size_t n = 0;
  for (const std::string& line : Lines(ReadFileOrDie(session / "rgb.txt"))) n += line[0] != '#';
  return n;
}

TEST(ImuFusionTest, OneSecondBlackoutBrokenWithoutFusionBridgedByTheImuWithIt) {
  TempDir dir("recon-imu-blackout");
  const auto session = dir / "blackout";
  ASSERT_EQ(Recon({"synth", session.string(), "--frames", "180", "--seed", "3", "--blackout", "2.5:1.0"}).exit_code, 0);
  const auto work = dir / "work";
  const RunOutcome vision = RunSession(session, work, "vision", kVisionOnly);
  const RunOutcome fused = RunSession(session, work, "fused", {"registration.fusion=vote"});
  ASSERT_TRUE(vision.ran) << vision.err;
  ASSERT_TRUE(fused.ran) << fused.err;

  // Vision only: the blacked-out pairs fail and are marked broken; the ATE is reported.
  const auto reg_vision = StageOf(vision.run, "registration")["summary"];
  EXPECT_EQ(reg_vision["fusion"], "none");
  EXPECT_GE(reg_vision["broken"].get<int>(), 25) << "1 s at 30 fps is ~30 pairs without vision";
  std::printf("blackout 1 s, vision only: %d broken pairs, ATE odometry %.4f m, optimised %.4f m\n",
              reg_vision["broken"].get<int>(), vision.ate_odometry, vision.ate);
  RecordProperty("ate_vision_only", std::to_string(vision.ate));

  // Fusion: the same pairs are bridged by IMU edges carrying the IMU's covariance; every vote is recorded.
  const auto reg_fused = StageOf(fused.run, "registration")["summary"];
  EXPECT_EQ(reg_fused["fusion"], "vote");
  EXPECT_GE(reg_fused["broken"].get<int>(), 25);
  int voted = 0, imu_bridged = 0;
  for (const Edge& e : Edges(work, "fused")) {
    if (e.j != e.i + 1) continue;
    ASSERT_TRUE(e.vote.has_value()) << e.i << "-" << e.j;
    EXPECT_FALSE(e.vote->rule.empty());
    ++voted;
  }
  const auto graph = nlohmann::json::parse(ReadFileOrDie(work / "runs" / "fused" / "pose_graph.json"));
  for (const auto& e : graph["edges"]) imu_bridged += e["type"] == "broken";
  EXPECT_EQ(voted, 179);
  EXPECT_GT(imu_bridged, 0) << "the blackout reaches the pose graph as broken edges";
  std::printf("blackout 1 s, fused: %d broken pairs bridged by the IMU, vote rules %s, ATE odometry %.4f m, "
              "optimised %.4f m\n",
              reg_fused["broken"].get<int>(), reg_fused["vote_rules"].dump().c_str(), fused.ate_odometry, fused.ate);
  RecordProperty("ate_fused", std::to_string(fused.ate));
  EXPECT_FALSE(Catastrophic(fused, FramesWritten(session)));
  EXPECT_LE(fused.ate, 0.05);
}


// Roll and pitch of a trajectory against the ground truth: the angle between gravity in each camera
// frame as the estimate has it (world = the first camera) and as the ground truth has it, rms over
// the poses, degrees.
double TiltErrorRmsDeg(const std::filesystem::path& groundtruth, const std::filesystem::path& estimate) {
  const std::vector<StampedPose> gt = ReadTumTrajectory(groundtruth), est = ReadTumTrajectory(estimate);
  const Eigen::Vector3d down(0, 0, -1);  // the synthetic world's gravity direction
  std::optional<Eigen::Vector3d> world_down;
  double sum = 0;
  size_t n = 0;
  for (const StampedPose& e : est) {
    const auto it = std::min_element(gt.begin(), gt.end(),
                                     [&](const StampedPose& a, const StampedPose& b) { return std::abs(a.t - e.t) < std::abs(b.t - e.t); });
    if (it == gt.end() || std::abs(it->t - e.t) > 0.01) continue;
    if (!world_down) world_down = it->world_from_cam.linear().transpose() * down;
    const Eigen::Vector3d a = e.world_from_cam.linear().transpose() * *world_down;
    const Eigen::Vector3d b = it->world_from_cam.linear().transpose() * down;
    const double deg = std::acos(std::clamp(a.normalized().dot(b), -1.0, 1.0)) * 180 / M_PI;
    sum += deg * deg;
    ++n;
  }
  return n ? std::sqrt(sum / static_cast<double>(n)) : 1e9;
}

// An accelerometer-only session (the TUM kind: accelerometer.txt, no gyro) with a 1 s blackout: the
// motion model bridges the gap and tilts the trajectory; the gravity edges (optimisation.gravity_factors,
// on by `auto` for such sessions) pull roll and pitch back. Loop closure is off so that only they act.
// A TUM-style accelerometer-only copy of a synthetic session: imu.csv's accelerometer columns as
// accelerometer.txt, no gyro. session.yaml keeps declaring the IMU aligned and synchronised.
void MakeAccelerometerOnly(const std::filesystem::path& full, const std::filesystem::path& session) {
  CopyTree(full, session);
  std::string accel = "# timestamp ax ay az\n";
  for (const std::string& line : Lines(ReadFileOrDie(full / "imu.csv"))) {
    if (line[0] == '#') continue;
    std::vector<std::string> f;
    size_t at = 0;
    for (size_t comma; (comma = line.find(',', at)) != std::string::npos; at = comma + 1) f.push_back(line.substr(at, comma - at));
    f.push_back(line.substr(at));
    ASSERT_EQ(f.size(), 7u) << line;
    accel += f[0] + " " + f[4] + " " + f[5] + " " + f[6] + "\n";
  }
  WriteFileAtomic(session / "accelerometer.txt", accel);
  std::filesystem::remove(session / "imu.csv");
  std::string yaml = ReadFileOrDie(session / "session.yaml");
  const size_t file = yaml.find("file: imu.csv");
  ASSERT_NE(file, std::string::npos);
  yaml.replace(file, 13, "file: accelerometer.txt");
  WriteFileAtomic(session / "session.yaml", yaml);
}

const std::vector<std::string> kSmallSynth = {"--set", "synth.width=320",  "--set", "synth.height=240",
                                              "--set", "synth.fx=262.5",   "--set", "synth.fy=262.5",
                                              "--set", "synth.cx=159.5",   "--set", "synth.cy=119.5"};

TEST(ImuFusionTest, AccelerometerOnlySessionGravityEdgesBoundTheTilt) {
  TempDir dir("recon-imu-accel-only");
  const auto full = dir / "full";
  std::vector<std::string> synth = {"synth", full.string(), "--frames", "300", "--seed", "5", "--blackout", "4:1.0"};
  synth.insert(synth.end(), kSmallSynth.begin(), kSmallSynth.end());
  ASSERT_EQ(Recon(synth).exit_code, 0);
  const auto session = dir / "accel_only";
  MakeAccelerometerOnly(full, session);
  if (HasFatalFailure()) return;

  const auto work = dir / "work";
  const std::vector<std::string> no_loops = {"loop_closure.enabled=false"};
  const RunOutcome off = RunSession(session, work, "off", {"loop_closure.enabled=false", "optimisation.gravity_factors=off"});
  const RunOutcome on = RunSession(session, work, "auto", no_loops);
  ASSERT_TRUE(off.ran) << off.err;
  ASSERT_TRUE(on.ran) << on.err;
  EXPECT_EQ(on.run["session"]["imu"]["gyro"], false);
  const auto gravity = StageOf(on.run, "optimisation")["summary"]["gravity"];
  EXPECT_EQ(gravity["enabled"], true) << gravity.dump();
  EXPECT_GT(gravity["edges"].get<int>(), 10) << gravity.dump();
  const double tilt_off = TiltErrorRmsDeg(session / "groundtruth.txt", work / "runs" / "off" / "trajectory.txt");
  const double tilt_on = TiltErrorRmsDeg(session / "groundtruth.txt", work / "runs" / "auto" / "trajectory.txt");
  std::printf("accelerometer only, 1 s blackout: tilt error rms %.2f deg without gravity edges, %.2f deg with %d; "
              "ATE %.4f -> %.4f m\n",
              tilt_off, tilt_on, gravity["edges"].get<int>(), off.ate, on.ate);
  RecordProperty("tilt_off_deg", std::to_string(tilt_off));
  RecordProperty("tilt_on_deg", std::to_string(tilt_on));
  EXPECT_GT(tilt_off, 2.0) << "the blackout should tilt the vision-only trajectory";
  EXPECT_LT(tilt_on, 0.5 * tilt_off);
  EXPECT_LE(on.ate, off.ate * 1.05);
}


// A real accelerometer as it comes (issue: "real accelerometers"): mounted 20 degrees off the camera
// and stamped 50 ms late, while session.yaml declares it aligned and synchronised. Trusting the
// declaration tilts the trajectory; the alignment from vision (optimisation.gravity_alignment: vision)
// finds the rotation and the offset, and its edges do no harm. With fast rotation no window is
// quasi-static, the alignment declines and `auto` adds no edge. Loop closure is off so that only the
// gravity edges act.
TEST(ImuFusionTest, MisMountedAccelerometerIsAlignedFromVisionAndFastRotationTurnsItOff) {
  TempDir dir("recon-imu-mounted");
  const auto work = dir / "work";
  struct Variant {
    std::string name;
    std::vector<std::string> synth;
  };
  const std::vector<Variant> variants = {
      {"mounted", {"--set", "synth.imu_mount_deg=20", "--set", "synth.imu_time_offset=0.05"}},
      {"fast", {"--set", "synth.imu_mount_deg=20", "--set", "synth.imu_time_offset=0.05", "--set", "synth.sway_deg=10"}}};
  for (const Variant& v : variants) {
    const auto full = dir / (v.name + "_full");
    std::vector<std::string> synth = {"synth", full.string(), "--frames", "300", "--seed", "1"};
    synth.insert(synth.end(), kSmallSynth.begin(), kSmallSynth.end());
    synth.insert(synth.end(), v.synth.begin(), v.synth.end());
    ASSERT_EQ(Recon(synth).exit_code, 0);
    const auto session = dir / v.name;
    MakeAccelerometerOnly(full, session);
    if (HasFatalFailure()) return;
    const RunOutcome off =
        RunSession(session, work, v.name + "_off", {"loop_closure.enabled=false", "optimisation.gravity_factors=off"});
    const RunOutcome declared = RunSession(session, work, v.name + "_declared",
                                           {"loop_closure.enabled=false", "optimisation.gravity_alignment=declared"});
    const RunOutcome aligned = RunSession(session, work, v.name + "_auto", {"loop_closure.enabled=false"});
    ASSERT_TRUE(off.ran && declared.ran && aligned.ran) << off.err << declared.err << aligned.err;
    const auto gravity = StageOf(aligned.run, "optimisation")["summary"]["gravity"];
    const auto& alignment = gravity["alignment"];
    std::printf("%s: ATE gravity off %.4f m, declared alignment %.4f m, vision alignment %.4f m; %s\n", v.name.c_str(),
                off.ate, declared.ate, aligned.ate, gravity.dump().c_str());
    RecordProperty(v.name + "_ate_off", std::to_string(off.ate));
    RecordProperty(v.name + "_ate_declared", std::to_string(declared.ate));
    RecordProperty(v.name + "_ate_auto", std::to_string(aligned.ate));
    // Without a gyro the prediction is the motion model's (registration.prediction auto).
    EXPECT_EQ(StageOf(aligned.run, "registration")["summary"]["imu_prediction"], false);
    if (v.name == "mounted") {
      ASSERT_EQ(alignment["ok"], true) << gravity.dump();
      EXPECT_EQ(alignment["estimated"], true);
      EXPECT_NEAR(alignment["declared_error_deg"].get<double>(), 20, 3);
      EXPECT_NEAR(alignment["time_offset_s"].get<double>(), 0.05, 0.02);
      EXPECT_GT(gravity["edges"].get<int>(), 10);
      EXPECT_LE(aligned.ate, off.ate * 1.05);
      EXPECT_GT(declared.ate, aligned.ate) << "the declared alignment should hurt here";
    } else {
      EXPECT_EQ(alignment["ok"], false) << gravity.dump();
      EXPECT_EQ(gravity["enabled"], false);
      EXPECT_EQ(gravity["edges"], 0);
      EXPECT_EQ(aligned.ate, off.ate);
    }
  }
}

// Ten short sessions with random seeds and a random vision blackout or dropped-frame stretch (seeded
// from a fixed master seed, so the test is reproducible): every session is run vision-only and fused.
// Quarter-VGA images keep the 20 runs within ~3 minutes on 2 cores.
TEST(ImuFusionTest, CatastrophicFailureRateOverRandomSessions) {
  TempDir dir("recon-imu-rate");
  std::mt19937 rng(20261212);
  const auto uniform = [&](double a, double b) { return std::uniform_real_distribution<double>(a, b)(rng); };
  constexpr int kSessions = 10;
  int failed_vision = 0, failed_fused = 0;
  std::vector<double> ate_vision, ate_fused;
  for (int n = 0; n < kSessions; ++n) {
    const int seed = std::uniform_int_distribution<int>(1, 100000)(rng);
    const bool blackout = uniform(0, 1) < 0.6;
    const double start = uniform(1.5, 3.0);
    const double duration = blackout ? uniform(0.5, 1.2) : uniform(0.3, 1.0);
    const std::string event = fmt::format("{:.2f}:{:.2f}", start, duration);
    const auto session = dir / fmt::format("s{}", n);
    ASSERT_EQ(Recon({"synth", session.string(), "--frames", "150", "--seed", std::to_string(seed),
                     blackout ? "--blackout" : "--drop", event, "--set", "synth.width=320", "--set",
                     "synth.height=240", "--set", "synth.fx=262.5", "--set", "synth.fy=262.5", "--set",
                     "synth.cx=159.5", "--set", "synth.cy=119.5"})
                  .exit_code,
              0);
    std::printf("session %d: seed %d, %s %s s\n", n, seed, blackout ? "blackout" : "drop", event.c_str());
    std::fflush(stdout);
    const size_t frames = FramesWritten(session);
    const auto work = dir / fmt::format("w{}", n);
    const RunOutcome vision = RunSession(session, work, "vision", kVisionOnly);
    const RunOutcome fused = RunSession(session, work, "fused", {"registration.fusion=vote"});
    const bool cat_vision = Catastrophic(vision, frames), cat_fused = Catastrophic(fused, frames);
    failed_vision += cat_vision;
    failed_fused += cat_fused;
    ate_vision.push_back(vision.ate);
    ate_fused.push_back(fused.ate);
    std::printf("  vision-only ATE %.4f m%s, fused ATE %.4f m%s\n", vision.ate,
                cat_vision ? (vision.ran ? " (catastrophic)" : " (catastrophic: tracking lost)") : "", fused.ate,
                cat_fused ? (fused.ran ? " (catastrophic)" : " (catastrophic: tracking lost)") : "");
    EXPECT_TRUE(fused.ran) << fused.err;
  }
  std::printf("catastrophic failure rate (ATE > %.2f m or tracking lost) over %d sessions: vision only %d/%d "
              "(%.0f%%), fused %d/%d (%.0f%%)\n",
              kCatastrophicAte, kSessions, failed_vision, kSessions, 100.0 * failed_vision / kSessions, failed_fused,
              kSessions, 100.0 * failed_fused / kSessions);
  RecordProperty("failure_rate_vision_only", std::to_string(static_cast<double>(failed_vision) / kSessions));
  RecordProperty("failure_rate_fused", std::to_string(static_cast<double>(failed_fused) / kSessions));
  EXPECT_EQ(failed_fused, 0);
  EXPECT_LE(failed_fused, failed_vision);
}

// fr3/teddy and fr3/cabinet carry no IMU at all (PROVENANCE.txt), so "fused" there is the fusion of the
// 2D and 3D estimates: `combined` (CombineEstimates) and the vote of 2D against 3D (fusion=vote without
// an IMU). Records the ATE of 2D, 3D and both fused variants; the better fused one must be within 2 mm
// of the best single method. Measured: on teddy combined is the best of all (0.0176 m against 2D
// 0.0225 and 3D 0.0199); on cabinet, where 2D fails on most pairs and only 6 pairs agree (too few to
// calibrate the 2D covariance), combined trails 3D alone by 0.5 mm (0.0135 against 0.0130), so the
// bound is not "no worse".
TEST(ImuFusionTest, CabinetTwoDThreeDAndFused) {
  ExpectFusedNearTheBestSingleMode(SourceDir() / "sample_data" / "rgbd_dataset_freiburg3_cabinet_keyframes");
}

}  // namespace
}  // namespace recon::test
