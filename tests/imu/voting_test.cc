// Tests of the trust vote: one test per rule, and the information-weighted fusion.
#include <gtest/gtest.h>

#include <cmath>
#include <optional>

#include "stages/imu/trust_vote.h"

namespace recon {
namespace {

constexpr double kPi = 3.14159265358979323846;

Eigen::Isometry3d Truth() {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(0.05, Eigen::Vector3d(0.2, 1, 0.1).normalized()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(0.02, -0.01, 0.03);
  return T;
}

// The truth moved by `dx` metres along x and rotated by `deg` degrees about z (in frame j).
Estimate Make(const std::string& source, double dx, double deg, double quality = 0.9, double info = 1e4) {
  Estimate e;
  e.T_i_j = Truth();
  e.T_i_j.translate(Eigen::Vector3d(dx, 0, 0));
  e.T_i_j.rotate(Eigen::AngleAxisd(deg * kPi / 180, Eigen::Vector3d::UnitZ()));
  e.information = Information6::Identity() * info;
  e.source = source;
  e.quality = quality;
  return e;
}

double ErrorX(const VoteResult& r) { return (Truth().inverse() * r.T_i_j).translation().x(); }

const VoteOptions kOptions;  // 3 cm, 2 deg, 1 s gap, 3D fitness 0.5

TEST(TrustVote, AllThreeAgreeAreFused) {
  const VoteResult r = Vote(Make("2d", 0.005, 0.2), Make("3d", -0.005, -0.2), Make("imu", 0.0, 0.0), 0.03, kOptions);
  ASSERT_TRUE(r.ok);
  EXPECT_EQ(r.rule, "all_agree");
  EXPECT_EQ(r.used, (std::vector<std::string>{"2d", "3d", "imu"}));
  EXPECT_NEAR(ErrorX(r), 0.0, 1e-6);  // equal weights: the mean
  EXPECT_NEAR(r.information(0, 0), 3e4, 1e-3);
  EXPECT_FALSE(r.reason.empty());
}

TEST(TrustVote, EachSingleDisagreementIsDropped) {
  const Estimate good2d = Make("2d", 0.002, 0.1), good3d = Make("3d", -0.002, 0.0), good_imu = Make("imu", 0, -0.1);
  struct Case {
    std::optional<Estimate> e2d, e3d, imu;
    std::string rule;
  };
  const Case cases[] = {{Make("2d", 0.2, 0), good3d, good_imu, "drop_2d"},
                        {good2d, Make("3d", 0, 10), good_imu, "drop_3d"},
                        {good2d, good3d, Make("imu", -0.1, 5), "drop_imu"}};
  for (const Case& c : cases) {
    const VoteResult r = Vote(c.e2d, c.e3d, c.imu, 0.03, kOptions);
    ASSERT_TRUE(r.ok) << c.rule;
    EXPECT_EQ(r.rule, c.rule);
    EXPECT_EQ(r.used.size(), 2u);
    EXPECT_LT(std::abs(ErrorX(r)), 0.003) << c.rule;
  }
}

TEST(TrustVote, NonTransitiveAgreementDropsTheFartherOne) {
  // 2d ~ imu and 3d ~ imu, but 2d !~ 3d: the IMU is the centre, 2d is farther from it.
  const VoteResult r = Vote(Make("2d", 0.025, 0), Make("3d", -0.01, 0), Make("imu", 0.0, 0), 0.03, kOptions);
  ASSERT_TRUE(r.ok);
  EXPECT_EQ(r.rule, "drop_2d");
  EXPECT_EQ(r.used, (std::vector<std::string>{"3d", "imu"}));
}

TEST(TrustVote, AllDisagreeShortGapTrustsTheImu) {
  const VoteResult r = Vote(Make("2d", 0.1, 0), Make("3d", -0.1, 0), Make("imu", 0, 8), 0.5, kOptions);
  ASSERT_TRUE(r.ok);
  EXPECT_EQ(r.rule, "imu_short_gap");
  EXPECT_EQ(r.used, std::vector<std::string>{"imu"});
  EXPECT_NEAR((Truth().inverse() * r.T_i_j).translation().norm(), 0.0, 1e-9);
}

TEST(TrustVote, AllDisagreeLongGapFallsBackTo3dWithGoodFitness) {
  const VoteResult r = Vote(Make("2d", 0.1, 0), Make("3d", -0.1, 0, 0.8), Make("imu", 0, 8), 2.0, kOptions);
  ASSERT_TRUE(r.ok);
  EXPECT_EQ(r.rule, "3d_fallback");
  EXPECT_EQ(r.used, std::vector<std::string>{"3d"});
  EXPECT_NEAR(ErrorX(r), -0.1, 1e-9);
}

TEST(TrustVote, AllDisagreeLongGapPoorFitnessIsBroken) {
  const VoteResult r = Vote(Make("2d", 0.1, 0), Make("3d", -0.1, 0, 0.3), Make("imu", 0, 8), 2.0, kOptions);
  EXPECT_FALSE(r.ok);
  EXPECT_EQ(r.rule, "broken");
  EXPECT_TRUE(r.used.empty());
  EXPECT_NE(r.reason.find("0.30"), std::string::npos) << r.reason;
}

TEST(TrustVote, TwoEstimates) {
  // Agree: fused, weighted by information (3d has three times the 2d information).
  const VoteResult fused =
      Vote(Make("2d", 0.01, 0, 0.9, 1e4), Make("3d", -0.01, 0, 0.9, 3e4), std::nullopt, 0.03, kOptions);
  ASSERT_TRUE(fused.ok);
  EXPECT_EQ(fused.rule, "all_agree");
  EXPECT_NEAR(ErrorX(fused), 0.25 * 0.01 + 0.75 * -0.01, 1e-6);
  // Vision and IMU disagree: the IMU for a short gap, the vision estimate for a long one.
  const VoteResult shortgap = Vote(std::nullopt, Make("3d", 0.1, 0), Make("imu", 0, 0), 0.2, kOptions);
  EXPECT_EQ(shortgap.rule, "imu_short_gap");
  const VoteResult longgap = Vote(std::nullopt, Make("3d", 0.1, 0, 0.7), Make("imu", 0, 0), 3.0, kOptions);
  EXPECT_EQ(longgap.rule, "3d_fallback");
  const VoteResult weak = Vote(std::nullopt, Make("3d", 0.1, 0, 0.2), Make("imu", 0, 0), 3.0, kOptions);
  EXPECT_FALSE(weak.ok);
  EXPECT_EQ(weak.rule, "broken");
  // 2D and 3D disagree (no IMU, any gap): the higher-quality passing vision estimate.
  const VoteResult v2d = Vote(Make("2d", 0.1, 0, 0.9), Make("3d", 0, 0, 0.4), std::nullopt, 0.03, kOptions);
  EXPECT_EQ(v2d.rule, "2d_fallback");
  const VoteResult v3d = Vote(Make("2d", 0.1, 0, 0.6), Make("3d", 0, 0, 0.7), std::nullopt, 0.03, kOptions);
  EXPECT_EQ(v3d.rule, "3d_fallback");
  const VoteResult none = Vote(Make("2d", 0.1, 0, 0.1), Make("3d", 0, 0, 0.1), std::nullopt, 0.03, kOptions);
  EXPECT_FALSE(none.ok);
}

TEST(TrustVote, OneOrNoEstimate) {
  for (const char* source : {"2d", "3d", "imu"}) {
    const std::string s = source;
    const Estimate e = Make(s, 0.05, 1);
    const VoteResult r = Vote(s == "2d" ? std::optional<Estimate>(e) : std::nullopt,
                              s == "3d" ? std::optional<Estimate>(e) : std::nullopt,
                              s == "imu" ? std::optional<Estimate>(e) : std::nullopt, 5.0, kOptions);
    ASSERT_TRUE(r.ok) << s;
    EXPECT_EQ(r.rule, "single");
    EXPECT_EQ(r.used, std::vector<std::string>{s});
    EXPECT_TRUE(r.T_i_j.isApprox(e.T_i_j, 1e-12));
    EXPECT_TRUE(r.information.isApprox(e.information));
  }
  const VoteResult r = Vote(std::nullopt, std::nullopt, std::nullopt, 0.0, kOptions);
  EXPECT_FALSE(r.ok);
  EXPECT_EQ(r.rule, "broken");
}

TEST(TrustVote, MahalanobisGateAndFusionOfRotations) {
  VoteOptions o;
  o.mahalanobis_gate = 16.8;  // 99%, 6 dof
  // 2 cm apart: within 3 cm; d^2 = 2 with 1 cm sigma each (information 1e4), 200 with 1 mm sigma.
  EXPECT_TRUE(Agree(Make("2d", 0.0, 0), Make("3d", 0.02, 0), kOptions));
  EXPECT_TRUE(Agree(Make("2d", 0.0, 0), Make("3d", 0.02, 0), o));
  EXPECT_FALSE(Agree(Make("2d", 0.0, 0, 0.9, 1e6), Make("3d", 0.02, 0, 0.9, 1e6), o));  // 1 mm sigma
  const Estimate f = Fuse({Make("2d", 0, 1.0, 0.9, 1e4), Make("imu", 0, -0.5, 0.9, 2e4)});
  const Eigen::AngleAxisd d(Eigen::Matrix3d(Truth().linear().transpose() * f.T_i_j.linear()));
  EXPECT_NEAR(d.angle() * 180 / kPi, 0.0, 1e-6);  // (1 * 1 + 2 * -0.5) / 3 = 0
  VoteOptions bad;
  bad.agree_translation = 0;
  try {
    bad.Check();
    ADD_FAILURE() << "no error";
  } catch (const OptionError& e) {
    EXPECT_EQ(e.key(), "agree_translation");
  }
}

}  // namespace
}  // namespace recon
