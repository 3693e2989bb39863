// internal::TwoFolds: the viewpoint folds the classifier calibrates across.
#include "view_folds.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

namespace mugshot::internal {
namespace {

// n rows of dim bins around one of two histograms (a "sequence" each).
std::vector<float> TwoSequences(int n0, int n1, std::size_t dim,
                                std::mt19937* rng) {
  std::uniform_real_distribution<float> u(0.0f, 0.02f);
  std::vector<float> rows;
  for (int i = 0; i < n0 + n1; ++i) {
    for (std::size_t j = 0; j < dim; ++j) {
      const bool first = i < n0;
      const float base = (first ? j < dim / 2 : j >= dim / 2) ? 1.0f : 0.1f;
      rows.push_back(base + u(*rng));
    }
  }
  return rows;
}

TEST(ViewFoldsTest, SeparatesTwoSequences) {
  std::mt19937 rng(7);
  const std::vector<float> rows = TwoSequences(12, 9, 20, &rng);
  const std::vector<uint8_t> f = TwoFolds(rows, 20);
  ASSERT_EQ(f.size(), 21u);
  for (int i = 1; i < 12; ++i) EXPECT_EQ(f[i], f[0]) << i;
  for (int i = 12; i < 21; ++i) EXPECT_NE(f[i], f[0]) << i;
}

TEST(ViewFoldsTest, NoFoldsForFewViewsOrATinyFold) {
  std::mt19937 rng(8);
  EXPECT_TRUE(TwoFolds(TwoSequences(5, 4, 10, &rng), 10).empty());  // 9 < 10
  // 12 + 2: the second fold would hold fewer than kMinFoldViews.
  EXPECT_TRUE(TwoFolds(TwoSequences(12, 2, 10, &rng), 10).empty());
  // Identical rows cannot be split.
  EXPECT_TRUE(TwoFolds(std::vector<float>(30 * 4, 0.25f), 4).empty());
  EXPECT_TRUE(TwoFolds({}, 4).empty());
  EXPECT_TRUE(TwoFolds(std::vector<float>(40, 1.0f), 0).empty());
}

TEST(ViewFoldsTest, DeterministicAndOrderFollowsTheRows) {
  std::mt19937 rng(9);
  const std::vector<float> rows = TwoSequences(15, 15, 8, &rng);
  EXPECT_EQ(TwoFolds(rows, 8), TwoFolds(rows, 8));
}

}  // namespace
}  // namespace mugshot::internal

namespace mugshot::internal {
namespace {

// Rows on a closed loop (a turntable): row i sits at angle 2 pi i / n on a
// circle in two bins; rows at random angles have no order.
std::vector<float> Loop(int n, bool in_order, std::mt19937* rng) {
  std::uniform_real_distribution<float> u(0.0f, 6.2831853f);
  std::vector<float> rows;
  for (int i = 0; i < n; ++i) {
    const float a = in_order ? 6.2831853f * i / n : u(*rng);
    rows.push_back(1.0f + std::cos(a));
    rows.push_back(1.0f + std::sin(a));
    rows.push_back(0.5f);
  }
  return rows;
}

TEST(ViewFoldsTest, TellsASequenceFromRandomPoses) {
  std::mt19937 rng(11);
  EXPECT_TRUE(LooksLikeSequence(Loop(40, true, &rng), 3));
  EXPECT_FALSE(LooksLikeSequence(Loop(40, false, &rng), 3));
  // Too few views, or no dimension: never a sequence.
  EXPECT_FALSE(LooksLikeSequence(Loop(9, true, &rng), 3));
  EXPECT_FALSE(LooksLikeSequence(Loop(40, true, &rng), 0));
}

}  // namespace
}  // namespace mugshot::internal
