// ThreadPool (server/thread_pool.h): the bounded queue's refusal, idle(),
// which Classify reads to decide how many helper threads a request may
// borrow, and PastDeadline(), which the health watch reads.
#include "thread_pool.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <mutex>
#include <thread>

namespace mugshot::server {
namespace {

// A job that blocks until Release(); Started() waits for it to run.
class Gate {
 public:
  std::function<void()> Job() {
    return [this] {
      std::unique_lock lock(mu_);
      ++started_;
      cv_.notify_all();
      cv_.wait(lock, [this] { return open_; });
    };
  }
  void WaitStarted(int n) {
    std::unique_lock lock(mu_);
    cv_.wait(lock, [&] { return started_ >= n; });
  }
  void Release() {
    std::lock_guard lock(mu_);
    open_ = true;
    cv_.notify_all();
  }

 private:
  std::mutex mu_;
  std::condition_variable cv_;
  int started_ = 0;
  bool open_ = false;
};

// idle() is a snapshot that a job's end updates just after it returns, so
// the test polls (bounded) for the state it expects.
bool EventuallyIdle(const ThreadPool& pool, std::size_t want) {
  for (int i = 0; i < 2000; ++i) {
    if (pool.idle() == want) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  return pool.idle() == want;
}

TEST(ThreadPoolTest, IdleCountsWorkersWithNothingToDo) {
  Gate gate;  // outlives the pool's jobs
  ThreadPool pool(2, 4);
  EXPECT_EQ(pool.workers(), 2u);
  EXPECT_EQ(pool.idle(), 2u);
  ASSERT_TRUE(pool.TrySubmit(gate.Job()));
  gate.WaitStarted(1);
  EXPECT_EQ(pool.idle(), 1u);  // one runs
  ASSERT_TRUE(pool.TrySubmit(gate.Job()));
  gate.WaitStarted(2);
  EXPECT_EQ(pool.idle(), 0u);  // both run
  ASSERT_TRUE(pool.TrySubmit(gate.Job()));
  EXPECT_EQ(pool.idle(), 0u);  // and one waits
  EXPECT_EQ(pool.queued(), 1u);
  gate.Release();
  EXPECT_TRUE(EventuallyIdle(pool, 2u));
  pool.Shutdown();
  EXPECT_EQ(pool.idle(), 0u);
}

TEST(ThreadPoolTest, AQueuedJobTakesAnIdleWorkersShare) {
  Gate gate;
  ThreadPool pool(3, 8);
  ASSERT_TRUE(pool.TrySubmit(gate.Job()));
  gate.WaitStarted(1);
  EXPECT_EQ(pool.idle(), 2u);
  ASSERT_TRUE(pool.TrySubmit(gate.Job()));
  ASSERT_TRUE(pool.TrySubmit(gate.Job()));
  gate.WaitStarted(3);
  EXPECT_EQ(pool.idle(), 0u);
  gate.Release();
  EXPECT_TRUE(EventuallyIdle(pool, 3u));
}

TEST(ThreadPoolTest, AFullQueueRefusesAndSaysHowManyWait) {
  Gate gate;
  ThreadPool pool(1, 2);
  ASSERT_TRUE(pool.TrySubmit(gate.Job()));
  gate.WaitStarted(1);
  ASSERT_TRUE(pool.TrySubmit([] {}));
  ASSERT_TRUE(pool.TrySubmit([] {}));
  std::size_t queued = 0;
  EXPECT_FALSE(pool.TrySubmit([] {}, &queued));
  EXPECT_EQ(queued, 2u);
  gate.Release();
  pool.Shutdown();  // runs what was accepted
  EXPECT_EQ(pool.queued(), 0u);
  EXPECT_FALSE(pool.TrySubmit([] {}));
}

// PastDeadline counts the workers running work nobody waits for: a job
// whose deadline passed more than the grace before `now`. A job without a
// deadline, or within its grace, does not count.
TEST(ThreadPoolTest, PastDeadlineCountsWorkersRunningAbandonedCalls) {
  using Clock = std::chrono::system_clock;
  using std::chrono::milliseconds;
  using std::chrono::seconds;
  Gate gate;
  ThreadPool pool(3, 4);
  const Clock::time_point t0 = Clock::now();
  ASSERT_TRUE(pool.TrySubmit(gate.Job(), nullptr, t0 - seconds(10)));
  ASSERT_TRUE(pool.TrySubmit(gate.Job(), nullptr, t0 + seconds(10)));
  ASSERT_TRUE(pool.TrySubmit(gate.Job()));  // no deadline
  gate.WaitStarted(3);
  EXPECT_EQ(pool.PastDeadline(t0, milliseconds(2000)), 1u);
  EXPECT_EQ(pool.PastDeadline(t0, milliseconds(20000)), 0u);  // in its grace
  EXPECT_EQ(pool.PastDeadline(t0 + seconds(30), milliseconds(2000)), 2u);
  // A queued job waits: it is no worker's.
  ASSERT_TRUE(pool.TrySubmit(gate.Job(), nullptr, t0 - seconds(10)));
  EXPECT_EQ(pool.PastDeadline(t0, milliseconds(2000)), 1u);
  gate.Release();
  pool.Shutdown();
  EXPECT_EQ(pool.PastDeadline(t0 + seconds(30), milliseconds(0)), 0u);
}

}  // namespace
}  // namespace mugshot::server
