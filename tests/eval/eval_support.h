// Trajectories for the evaluation tests: the real fr1/desk ground truth of sample_data and
// perturbed estimates of it (shared by the default suite and the agreement tests on ../shared).
#pragma once

#include <algorithm>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "pipeline/core/trajectory_io.h"
#include "pipeline/eval/trajectory_metrics.h"
#include "tests/support/test_support.h"

namespace recon {

// The first `n` poses of the real fr1/desk ground truth (100 Hz).
inline std::vector<StampedPose> RealGroundTruth(size_t n) {
  std::vector<StampedPose> gt =
      ReadTumTrajectory(test::SampleDataDir() / "rgbd_dataset_freiburg1_desk_9frames" / "groundtruth.txt");
  gt.resize(std::min(n, gt.size()));
  return gt;
}

inline Eigen::Isometry3d RandomRigid(std::mt19937& rng, double angle_rad, double trans_m) {
  std::normal_distribution<double> normal(0.0, 1.0);
  const Eigen::Vector3d axis = Eigen::Vector3d(normal(rng), normal(rng), normal(rng)).normalized();
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.linear() = Eigen::AngleAxisd(angle_rad * normal(rng), axis).toRotationMatrix();
  t.translation() = trans_m * Eigen::Vector3d(normal(rng), normal(rng), normal(rng));
  return t;
}

struct Perturbation {
  size_t stride = 3;           // estimate rate = ground-truth rate / stride
  double jitter_s = 0.004;     // Gaussian time jitter
  double late_fraction = 0.03; // poses shifted by 30 ms (they must not associate)
  double drop_fraction = 0.1;  // missing poses
  double scale = 1.0;          // the estimate's positions are scaled by this (monocular)
  unsigned seed = 1;
};

// An estimate of `gt`: a rigid offset of the whole trajectory, per-pose noise (1 cm, 0.5 deg), time
// jitter, late and missing poses, an optional scale, and shuffled order.
inline std::vector<StampedPose> Perturb(const std::vector<StampedPose>& gt, const Perturbation& p) {
  std::mt19937 rng(p.seed);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  std::normal_distribution<double> normal(0.0, 1.0);
  const Eigen::Isometry3d offset = RandomRigid(rng, 0.5, 1.0);
  std::vector<StampedPose> est;
  for (size_t i = 0; i < gt.size(); i += p.stride) {
    if (uniform(rng) < p.drop_fraction) continue;
    StampedPose e;
    e.t = gt[i].t + p.jitter_s * normal(rng) + (uniform(rng) < p.late_fraction ? 0.03 : 0.0);
    e.world_from_cam = offset * gt[i].world_from_cam * RandomRigid(rng, 0.5 * M_PI / 180, 0.01);
    e.world_from_cam.translation() *= p.scale;
    est.push_back(e);
  }
  std::shuffle(est.begin(), est.end(), rng);
  return est;
}

struct AgreementDiff {
  double max_abs_diff = 0;
};

inline void ExpectStatsNear(const nlohmann::json& ref, const std::optional<ErrorStats>& ours, const std::string& what,
                     AgreementDiff* cmp) {
  ASSERT_FALSE(ref.is_null()) << what;
  ASSERT_TRUE(ours.has_value()) << what;
  const std::pair<const char*, double> fields[] = {{"rmse", ours->rmse}, {"mean", ours->mean},
                                                   {"median", ours->median}, {"std", ours->std},
                                                   {"min", ours->min}, {"max", ours->max}};
  for (const auto& [name, value] : fields) {
    const double diff = std::abs(ref.at(name).get<double>() - value);
    cmp->max_abs_diff = std::max(cmp->max_abs_diff, diff);
    EXPECT_LE(diff, 1e-6) << what << "." << name << ": trajeval " << ref.at(name) << ", ours " << value;
  }
}

}  // namespace recon
