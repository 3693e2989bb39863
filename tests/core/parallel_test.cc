// Tests of internal::ParallelChunks (core/src/parallel.h), the fork-join
// loop of the index build and the calibration: chunks in order, covering
// every item once, exceptions carried back to the caller.
#include "parallel.h"

#include <gtest/gtest.h>

#include <mutex>
#include <numeric>
#include <stdexcept>
#include <vector>

namespace mugshot::internal {
namespace {

class ParallelChunksTest : public ::testing::Test {
 protected:
  void TearDown() override { BulkThreadsOverride() = 0; }
};

TEST_F(ParallelChunksTest, ChunksAreOrderedAndCoverEveryItemOnce) {
  BulkThreadsOverride() = 4;
  const std::size_t n = 1003;
  ASSERT_EQ(ChunkCount(n, 100), 4u);
  std::vector<int> hits(n, 0);
  std::vector<std::pair<std::size_t, std::size_t>> ranges(4);
  ParallelChunks(n, 100, [&](std::size_t c, std::size_t b, std::size_t e) {
    ranges[c] = {b, e};
    for (std::size_t i = b; i < e; ++i) ++hits[i];  // disjoint ranges
  });
  EXPECT_EQ(ranges.front().first, 0u);
  EXPECT_EQ(ranges.back().second, n);
  for (std::size_t c = 1; c < ranges.size(); ++c) {
    EXPECT_EQ(ranges[c].first, ranges[c - 1].second) << c;
    EXPECT_LT(ranges[c].first, ranges[c].second) << c;
  }
  for (std::size_t i = 0; i < n; ++i) ASSERT_EQ(hits[i], 1) << i;
}

TEST_F(ParallelChunksTest, SmallWorkAndOneThreadRunInline) {
  BulkThreadsOverride() = 4;
  EXPECT_EQ(ChunkCount(150, 100), 1u);
  EXPECT_EQ(ChunkCount(0, 100), 1u);
  int calls = 0;
  ParallelChunks(0, 100, [&](std::size_t c, std::size_t b, std::size_t e) {
    ++calls;
    EXPECT_EQ(c, 0u);
    EXPECT_EQ(b, e);
  });
  EXPECT_EQ(calls, 1);
  BulkThreadsOverride() = 1;
  EXPECT_EQ(ChunkCount(100000, 10), 1u);
}

TEST_F(ParallelChunksTest, AnExceptionReachesTheCallerAfterAllJoined) {
  BulkThreadsOverride() = 3;
  std::mutex mu;
  std::vector<std::size_t> finished;
  EXPECT_THROW(ParallelChunks(300, 50,
                              [&](std::size_t c, std::size_t, std::size_t) {
                                if (c == 1) throw std::runtime_error("chunk 1");
                                std::lock_guard lock(mu);
                                finished.push_back(c);
                              }),
               std::runtime_error);
  // The other chunks ran to the end before the rethrow.
  EXPECT_EQ(finished.size(), 2u);
}

}  // namespace
}  // namespace mugshot::internal
