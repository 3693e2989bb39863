// A small fixed-size worker pool with a bounded queue, so that a burst of
// requests is refused early (RESOURCE_EXHAUSTED) instead of piling up
// unbounded PCL work and memory.
#pragma once

#include <condition_variable>
#include <cstddef>
#include <deque>
#include <functional>
#include <mutex>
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

  // Queues the job unless the queue already holds queue_limit jobs or the
  // pool is shutting down. On refusal returns false and sets *queued (if
  // given) to the number of jobs waiting.
  bool TrySubmit(std::function<void()> job, std::size_t* queued = nullptr);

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
  std::deque<std::function<void()>> queue_;
  bool stopping_ = false;
  std::size_t running_ = 0;  // jobs being run, guarded by mu_
  std::vector<std::thread> threads_;
};

}  // namespace mugshot::server
