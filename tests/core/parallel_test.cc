// Tests of the fork-join loops of core/src/parallel.h: ParallelChunks (the
// index build and the calibration: chunks in order, covering every item
// once, exceptions carried back to the caller) and ParallelFor (a scene's
// clusters: every item once, stopping, the stop poll on the caller only),
// and RecognizeScene on several threads, which TSan runs (a ray-cast frame:
// no PCL I/O, whose OpenNI libraries TSan cannot load cleanly).
#include "parallel.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <mutex>
#include <numeric>
#include <set>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "mugshot/core/pipeline.h"
#include "pinhole_frame.h"
#include "scene_results.h"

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

TEST(ParallelForTest, EveryItemOnceOnUpToThreadsThreads) {
  for (std::size_t threads : {0u, 1u, 2u, 4u, 64u}) {
    const std::size_t n = 257;
    std::vector<std::atomic<int>> hits(n);
    std::mutex mu;
    std::set<std::thread::id> ids;
    const std::size_t called = ParallelFor(
        n, threads,
        [&](std::size_t i) {
          ++hits[i];
          std::lock_guard lock(mu);
          ids.insert(std::this_thread::get_id());
          return true;
        },
        [] { return false; });
    EXPECT_EQ(called, n) << threads;
    for (std::size_t i = 0; i < n; ++i) ASSERT_EQ(hits[i].load(), 1) << i;
    EXPECT_LE(ids.size(), std::max<std::size_t>(threads, 1)) << threads;
    if (threads <= 1) EXPECT_EQ(ids.count(std::this_thread::get_id()), 1u);
  }
  // Nothing to do: fn and stop are never called.
  int calls = 0;
  EXPECT_EQ(ParallelFor(
                0, 4, [&](std::size_t) { return ++calls, true; },
                [&] { return ++calls, false; }),
            0u);
  EXPECT_EQ(calls, 0);
}

TEST(ParallelForTest, OneThreadRunsInOrderAndPollsBeforeEachItem) {
  std::vector<std::size_t> order;
  int polls = 0;
  ParallelFor(
      5, 1,
      [&](std::size_t i) {
        order.push_back(i);
        EXPECT_EQ(polls, static_cast<int>(i) + 1);
        return true;
      },
      [&] { return ++polls, false; });
  EXPECT_EQ(order, (std::vector<std::size_t>{0, 1, 2, 3, 4}));
  EXPECT_EQ(polls, 5);  // not again once everything is claimed
}

TEST(ParallelForTest, FalseFromAnItemSkipsTheUnclaimedOnes) {
  std::vector<std::atomic<int>> hits(100);
  const std::size_t called = ParallelFor(
      100, 1,
      [&](std::size_t i) {
        ++hits[i];
        return i != 10;
      },
      [] { return false; });
  EXPECT_EQ(called, 11u);
  for (std::size_t i = 0; i < 100; ++i)
    EXPECT_EQ(hits[i].load(), i <= 10 ? 1 : 0) << i;
  // With helpers the items already claimed finish, but it still stops long
  // before the end (each other item takes 1 ms, so a missed stop would run
  // them all).
  std::atomic<int> total{0};
  const std::size_t called4 = ParallelFor(
      1000, 4,
      [&](std::size_t i) {
        ++total;
        if (i == 0) return false;
        std::this_thread::sleep_for(std::chrono::milliseconds(1));
        return true;
      },
      [] { return false; });
  EXPECT_LT(called4, 500u);
  EXPECT_EQ(static_cast<std::size_t>(total.load()), called4);
}

TEST(ParallelForTest, StopIsPolledOnTheCallingThreadOnly) {
  const std::thread::id caller = std::this_thread::get_id();
  std::atomic<int> polls{0}, foreign{0};
  std::atomic<int> ran{0};
  const std::size_t called = ParallelFor(
      64, 4,
      [&](std::size_t) {
        ++ran;
        // Hold each item until the caller has polled once (bounded, so a
        // caller that never polls fails the test instead of hanging it):
        // the helpers can then claim at most one item each before the
        // caller gets to claim, however the threads are scheduled.
        for (int i = 0; i < 2000 && polls.load() == 0; ++i) {
          std::this_thread::sleep_for(std::chrono::milliseconds(1));
        }
        // 1 ms per item: the helpers cannot finish all 64 while the caller
        // runs its three.
        std::this_thread::sleep_for(std::chrono::milliseconds(1));
        return true;
      },
      [&] {
        ++polls;
        if (std::this_thread::get_id() != caller) ++foreign;
        return polls.load() > 3;  // stops after the caller's third claim
      });
  EXPECT_EQ(foreign.load(), 0);
  EXPECT_GT(polls.load(), 0);
  EXPECT_EQ(static_cast<std::size_t>(ran.load()), called);
  EXPECT_LT(called, 64u);  // the caller's stop took effect
}

TEST(ParallelForTest, TheLowestIndexExceptionIsRethrownAfterAllJoined) {
  std::atomic<int> finished{0};
  try {
    ParallelFor(
        3, 3,
        [&](std::size_t i) -> bool {
          if (i > 0) throw std::runtime_error("item " + std::to_string(i));
          // Item 0 outlasts the others, which must still be joined.
          std::this_thread::sleep_for(std::chrono::milliseconds(20));
          ++finished;
          return true;
        },
        [] { return false; });
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    // Item 1 is always claimed (claims go in index order and only a throw
    // stops the loop) and throws; item 2 may or may not have run.
    EXPECT_STREQ(e.what(), "item 1");
  }
  EXPECT_EQ(finished.load(), 1);
}

// Four boxes on a table in a VGA frame: the parallel clusters give what one
// thread gives, in the same order.
TEST(ParallelForTest, RecognizeSceneOnSeveralThreadsEqualsOne) {
  const testing::PinholeFrame frame(640, 480, 0.35f,
                                    {{-0.30f, -0.20f, 1.10f, 1.18f, 0.16f},
                                     {-0.10f, -0.02f, 1.00f, 1.06f, 0.09f},
                                     {0.05f, 0.17f, 1.05f, 1.15f, 0.12f},
                                     {0.24f, 0.30f, 0.95f, 1.01f, 0.06f}});
  PipelineOptions opt;
  opt.max_objects = 0;
  auto seg = SegmentScene(frame.cloud, opt.segmentation);
  ASSERT_TRUE(seg.ok()) << seg.status();
  ASSERT_EQ(seg->objects.size(), 4u);
  ModelSet set;
  for (std::size_t i = 0; i < seg->objects.size(); ++i) {
    auto d = ComputeDescriptors(*seg->objects[i].cloud, seg->plane.coefficients,
                                opt.descriptors);
    ASSERT_TRUE(d.ok()) << d.status();
    ASSERT_TRUE(
        set.Add({static_cast<int64_t>(i + 1), "box" + std::to_string(i), *d})
            .ok());
  }
  opt.threads = 1;
  auto serial = RecognizeScene(frame.cloud, set, opt);
  ASSERT_TRUE(serial.ok()) << serial.status();
  ASSERT_EQ(serial->objects.size(), 4u);
  for (int threads : {2, 4}) {
    opt.threads = threads;
    auto par = RecognizeScene(frame.cloud, set, opt);
    ASSERT_TRUE(par.ok()) << par.status();
    testing::ExpectSameSceneResult(*serial, *par, threads);
  }
  // Each box is recognised as itself, so the slots were not shuffled.
  std::set<std::string> labels;
  for (const ObjectResult& o : serial->objects) {
    labels.insert(o.recognition.label);
  }
  EXPECT_EQ(labels.size(), 4u);
}

}  // namespace
}  // namespace mugshot::internal
