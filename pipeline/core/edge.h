// A relative-pose measurement between two frames: what registration produces and the pose graph
// consumes. Failure is data: a registration that does not converge is an Edge with ok = false and a
// reason, never an exception.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include <optional>
#include <string>
#include <vector>

namespace recon {

// 6x6 information over the right perturbation delta = (rho, phi) of T_i_j, i.e. T = T_i_j * Exp(delta),
// rho the translation part (m) first, phi the rotation part (rad) second.
using Information6 = Eigen::Matrix<double, 6, 6>;

// One estimator's result for a frame pair, kept beside the estimate an edge selected: the 2D
// registration (ORB + RANSAC) or the 3D one (global registration + ICP). JSON: an object with ok,
// reason, method, T_i_j, information, inliers, rmse and the estimator's diagnostics.
struct PairEstimate {
  bool ok = false;
  std::string method;  // 2d | 3d
  std::string reason;
  Eigen::Isometry3d T_i_j = Eigen::Isometry3d::Identity();
  Information6 information = Information6::Zero();
  int inliers = 0;
  double rmse = 0;
  std::optional<double> quality;  // in [0, 1] when ok: the 2D inlier ratio, the 3D ICP fitness
  nlohmann::json diagnostics = nlohmann::json::object();
};

// How a combined edge's estimate was chosen from its 2D and 3D estimates (register_3d.h CombineEstimates).
enum class Combination {
  kNone,        // not a combined edge
  kAgree,       // both ok and agreeing: the 3D estimate refined from the 2D guess (fused by information)
  kDisagree,    // both ok, disagreeing: the one that aligns the clouds better
  kOnly2d,      // 3D failed
  kOnly3d,      // 2D failed
  kBothFailed,
};

// The first words of a combined edge's note for the two cases where both estimates are ok.
inline constexpr const char* kCombinationAgree = "2d and 3d agree";
inline constexpr const char* kCombinationDisagree = "2d and 3d disagree";

// The trust vote's decision for a pair (stages/imu/trust_vote.h).
struct VoteRecord {
  bool ok = false;
  std::string rule;               // all_agree, drop_imu, single, 3d_fallback, broken, ...
  std::string reason;
  std::vector<std::string> used;  // the estimates the result is made of: 2d, 3d, imu
  bool uses_vision = false;
  bool trusted = false;
  Eigen::Isometry3d T_i_j = Eigen::Isometry3d::Identity();
  Information6 information = Information6::Zero();
};

// The IMU's preintegrated estimate of a pair, as the vote saw it.
struct ImuRecord {
  bool ok = false;
  std::string reason;
  Eigen::Isometry3d T_i_j = Eigen::Isometry3d::Identity();  // valid when ok
  Eigen::Vector3d velocity_i = Eigen::Vector3d::Zero();     // m/s, world, at frame i (valid when ok)
};

struct Edge {
  int i = -1;                      // session frame index of the reference frame
  int j = -1;                      // session frame index of the other frame
  double t_i = 0, t_j = 0;         // their timestamps, s
  std::string type = "odometry";   // odometry | loop | broken
  std::string method;              // which estimator produced it: 2d, 3d, combined, imu, motion_prior
  bool ok = false;                 // false: T_i_j is not a measurement (reason says why)
  std::string reason;              // why it failed, or notes on how it was obtained
  Eigen::Isometry3d T_i_j = Eigen::Isometry3d::Identity();  // maps points of frame j into frame i
  Information6 information = Information6::Zero();
  int inliers = 0;                 // correspondences supporting T_i_j
  double rmse = 0;                 // m, of the inlier 3D residuals
  // The estimator's quality in [0, 1] when ok and method is 2d (RANSAC inlier ratio) or 3d (ICP fitness).
  std::optional<double> quality;
  nlohmann::json diagnostics = nlohmann::json::object();  // estimator-specific figures and timings

  // Combined registration: both estimates, how one was chosen and why (JSON: diagnostics "2d", "3d", "path").
  std::optional<PairEstimate> estimate_2d, estimate_3d;
  Combination combination = Combination::kNone;
  std::string combination_note;
  // With the trust vote: its decision and the IMU's estimate (JSON: diagnostics "vote", "imu").
  std::optional<VoteRecord> vote;
  std::optional<ImuRecord> imu;
};

// The edge's own estimate as a PairEstimate (for combining it with another).
PairEstimate EstimateOf(const Edge& edge);
// The estimate of a combined edge by method ("2d" or "3d"), else the edge's own when its method is
// that one; nullopt when the edge has no such estimate.
std::optional<PairEstimate> SubEstimate(const Edge& edge, const std::string& method);

// The JSON record of an edge (cache entries, edges.json, loops.json): the typed sub-records are written
// into "diagnostics" beside the estimator's own figures.
nlohmann::json EdgeToJson(const Edge& edge);
// Inverse of EdgeToJson; throws std::runtime_error on a malformed record.
Edge EdgeFromJson(const nlohmann::json& j);

nlohmann::json PairEstimateToJson(const PairEstimate& e);
PairEstimate PairEstimateFromJson(const nlohmann::json& j);

// A 4x4 row-major list of an isometry, and back (for JSON).
nlohmann::json IsometryToJson(const Eigen::Isometry3d& T);
Eigen::Isometry3d IsometryFromJson(const nlohmann::json& j);

// A 6x6 information matrix as 36 row-major numbers, and back (throws std::runtime_error otherwise).
nlohmann::json InformationToJson(const Information6& info);
Information6 InformationFromJson(const nlohmann::json& j);

}  // namespace recon
