// Tests of core/src/sync.h: WriterPriorityMutex excludes writers from
// readers and from each other, lets readers share, and lets a writer in
// while readers keep arriving (the reason it exists: glibc's rwlock prefers
// readers). TSan runs this binary. Every wait is bounded, so a broken lock
// fails the test instead of hanging it.
#include "sync.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <mutex>
#include <thread>
#include <vector>

namespace mugshot::internal {
namespace {

using Clock = std::chrono::steady_clock;

// Two fields a writer changes together; a reader must never see them apart.
struct Pair {
  WriterPriorityMutex mu;
  long a GUARDED_BY(mu) = 0;
  long b GUARDED_BY(mu) = 0;
};

TEST(WriterPriorityMutexTest, ReadersNeverSeeAHalfWrite) {
  Pair p;
  std::atomic<bool> torn{false};
  std::vector<std::thread> threads;
  for (int w = 0; w < 2; ++w) {
    threads.emplace_back([&] {
      for (int i = 0; i < 20000; ++i) {
        WriterLock lock(&p.mu);
        ++p.a;
        ++p.b;
      }
    });
  }
  for (int r = 0; r < 2; ++r) {
    threads.emplace_back([&] {
      for (int i = 0; i < 20000; ++i) {
        ReaderLock lock(&p.mu);
        if (p.a != p.b) torn = true;
      }
    });
  }
  for (auto& t : threads) t.join();
  EXPECT_FALSE(torn.load());
  ReaderLock lock(&p.mu);
  EXPECT_EQ(p.a, 40000);
  EXPECT_EQ(p.b, 40000);
}

TEST(WriterPriorityMutexTest, ReadersShareTheLock) {
  WriterPriorityMutex mu;
  // Both readers hold the lock at once: each waits, holding it, until the
  // other has arrived. An exclusive lock would leave the second outside.
  std::mutex m;
  std::condition_variable cv;
  int inside = 0;
  bool both = true;
  auto reader = [&] {
    ReaderLock lock(&mu);
    std::unique_lock l(m);
    ++inside;
    cv.notify_all();
    if (!cv.wait_for(l, std::chrono::seconds(30), [&] { return inside == 2; }))
      both = false;
  };
  std::thread t1(reader), t2(reader);
  t1.join();
  t2.join();
  EXPECT_TRUE(both) << "the second reader was kept out while the first held the lock";
}

TEST(WriterPriorityMutexTest, AWriterGetsInWhileReadersKeepArriving) {
  WriterPriorityMutex mu;
  std::atomic<bool> stop{false};
  std::atomic<long> reads{0};
  // Four readers whose holds overlap, so that some reader always holds the
  // lock: a reader-preferring rwlock never lets the writer in.
  std::vector<std::thread> readers;
  for (int r = 0; r < 4; ++r) {
    readers.emplace_back([&] {
      while (!stop.load()) {
        ReaderLock lock(&mu);
        ++reads;
        std::this_thread::yield();
      }
    });
  }
  while (reads.load() < 1000) std::this_thread::yield();
  const auto start = Clock::now();
  std::atomic<bool> wrote{false};
  std::thread writer([&] {
    WriterLock lock(&mu);
    wrote = true;
  });
  // Bounded: the writer needs only the readers already inside to leave.
  while (!wrote.load() && Clock::now() - start < std::chrono::seconds(60)) {
    std::this_thread::yield();
  }
  const bool got_in = wrote.load();
  stop = true;
  writer.join();
  for (auto& t : readers) t.join();
  EXPECT_TRUE(got_in) << "the writer starved behind " << reads.load() << " reads";
}

TEST(MutexTest, ExcludesAndReleases) {
  Mutex mu;
  long n = 0;
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&] {
      for (int i = 0; i < 10000; ++i) {
        MutexLock lock(&mu);
        ++n;
      }
    });
  }
  for (auto& t : threads) t.join();
  EXPECT_EQ(n, 40000);
}

}  // namespace
}  // namespace mugshot::internal
