// A small fixed-size worker pool with a bounded queue, so that a burst of
// requests is refused early (RESOURCE_EXHAUSTED) instead of piling up
// unbounded PCL work and memory.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <deque>
#include <functional>
#include <mutex>
#include <set>
#include <thread>
#include <vector>

namespace mugshot::server {

// Ownership: owns its worker threads; jobs are moved in and destroyed after
// they run. Thread-safety: TrySubmit and Shutdown may be called from any
// thread (Shutdown from one thread only). Jobs must not throw (an escaping exception terminates, as in
// std::thread). After Shutdown() returns every accepted job has run.
class ThreadPool {
 public:
  // workers and queue_limit are clamped to >= 1. queue_limit counts jobs
  // waiting for a worker (running jobs are not counted).
  ThreadPool(std::size_t workers, std::size_t queue_limit);
  ~ThreadPool();  // calls Shutdown()
  ThreadPool(const ThreadPool&) = delete;
  ThreadPool& operator=(const ThreadPool&) = delete;

  using Deadline = std::chrono::system_clock::time_point;

  // Queues the job unless the queue already holds queue_limit jobs or the
  // pool is shutting down. On refusal returns false and sets *queued (if
  // given) to the number of jobs waiting. deadline: when the job's caller
  // stops waiting for it (Deadline::max(): never), for PastDeadline.
  bool TrySubmit(std::function<void()> job, std::size_t* queued = nullptr,
                 Deadline deadline = Deadline::max());

  // Workers running a job whose deadline passed more than `grace` before
  // `now`: work nobody waits for any more. When it equals workers(), the
  // pool serves nobody until one finishes (what a health check reports).
  std::size_t PastDeadline(Deadline now, std::chrono::milliseconds grace) const;

  // Stops accepting, runs everything already queued, joins the workers.
  // Idempotent.
  void Shutdown();

  std::size_t workers() const { return threads_.size(); }
  std::size_t queue_limit() const { return queue_limit_; }
  std::size_t queued() const;
  // Workers that neither run a job nor have one waiting for them: what a
  // running job may borrow for its own helper threads without the cores
  // being oversubscribed. A snapshot; 0 once the pool is shutting down.
  std::size_t idle() const;

 private:
  void Run();

  const std::size_t queue_limit_;
  mutable std::mutex mu_;
  std::condition_variable cv_;
  struct Job {
    std::function<void()> run;
    Deadline deadline;
  };
  std::deque<Job> queue_;  // guarded by mu_
  bool stopping_ = false;
  std::size_t running_ = 0;  // jobs being run, guarded by mu_
  std::multiset<Deadline> running_deadlines_;  // guarded by mu_
  std::vector<std::thread> threads_;
};

}  // namespace mugshot::server
