#include "pipeline/core/association.h"

#include <gtest/gtest.h>

#include <algorithm>

namespace recon {
namespace {

using Pairs = std::vector<std::pair<size_t, size_t>>;

TEST(EvalAssociationTest, NearestWithinMaxDtOneToOne) {
  const std::vector<double> a = {0.0, 1.0, 2.0, 3.0};
  const std::vector<double> b = {0.01, 0.99, 2.5, 3.015};
  EXPECT_EQ(AssociateByTime(a, b, 0.02), (Pairs{{0, 0}, {1, 1}, {3, 3}}));
}

TEST(EvalAssociationTest, MaxDtIsInclusive) {
  // Dyadic values, so that |dt| is exact.
  EXPECT_EQ(AssociateByTime({0.0}, {0.25}, 0.25), (Pairs{{0, 0}}));
  EXPECT_TRUE(AssociateByTime({0.0}, {0.25}, 0.125).empty());
}

TEST(EvalAssociationTest, GreedyBySmallestDt) {
  // Both a's want b0; the nearer one (a1) gets it and a0 stays unmatched.
  EXPECT_EQ(AssociateByTime({0.0, 0.75}, {1.0}, 1.0), (Pairs{{1, 0}}));
  // Each b is used at most once even when many a's are close.
  const Pairs dense = AssociateByTime({0.0, 0.001, 0.002, 0.003}, {0.0015}, 0.01);
  ASSERT_EQ(dense.size(), 1u);
  EXPECT_EQ(dense[0].second, 0u);
}

TEST(EvalAssociationTest, TiesGoToTheLowerIndexAndOnlyTheTwoNeighboursCompete) {
  // a0 and a1 are both 0.125 from b1: a0 wins the tie; a1 falls back to b2 (its other neighbour);
  // a0's other neighbour b0 is not used because a0 is already taken.
  const std::vector<double> a = {1.0, 1.25};
  const std::vector<double> b = {0.5, 1.125, 2.0};
  EXPECT_EQ(AssociateByTime(a, b, 1.0), (Pairs{{0, 1}, {1, 2}}));
  // A b beyond the two neighbours of a is never proposed: a1's only neighbour b2 goes to a0 (tie,
  // lower index), and a1 stays unmatched although b0 and b1 are free and within max_dt.
  EXPECT_EQ(AssociateByTime({1.0, 1.25}, {0.5, 0.75, 1.125}, 1.0), (Pairs{{0, 2}}));
  EXPECT_EQ(AssociateByTime({0.0, 1.0}, {0.0, 0.5}, 1.0), (Pairs{{0, 0}, {1, 1}}));
}

TEST(EvalAssociationTest, EmptyInputs) {
  EXPECT_TRUE(AssociateByTime({}, {1.0}, 1.0).empty());
  EXPECT_TRUE(AssociateByTime({1.0}, {}, 1.0).empty());
}

TEST(EvalAssociationTest, ResultIsSortedByAIndex) {
  const std::vector<double> a = {0.0, 0.1, 0.2, 0.3, 0.4};
  const std::vector<double> b = {0.401, 0.301, 0.199, 0.1, 0.002};
  std::vector<double> b_sorted = b;
  std::sort(b_sorted.begin(), b_sorted.end());
  const Pairs p = AssociateByTime(a, b_sorted, 0.02);
  ASSERT_EQ(p.size(), 5u);
  for (size_t k = 0; k < p.size(); ++k) EXPECT_EQ(p[k], std::make_pair(k, k));
}

}  // namespace
}  // namespace recon
