// Health that follows the workers: NOT_SERVING while every worker of the
// pool runs a call whose deadline passed more than `grace` ago (work nobody
// waits for, e.g. a stage that cannot be interrupted), SERVING again once
// one frees. A liveness probe then restarts a server that can no longer
// answer, where the default health service would say SERVING throughout.
#pragma once

#include <grpcpp/grpcpp.h>

#include <chrono>
#include <condition_variable>
#include <mutex>
#include <thread>

#include "thread_pool.h"

namespace mugshot::server {

// Ownership: borrows the pool and the server, which must outlive it; owns
// one thread, which checks every `period` and is joined by the destructor
// (or Stop). Thread-safety: Stop may be called from any thread, once.
class HealthWatch {
 public:
  HealthWatch(const ThreadPool* pool, grpc::Server* server,
              std::chrono::milliseconds grace,
              std::chrono::milliseconds period);
  ~HealthWatch();
  HealthWatch(const HealthWatch&) = delete;
  HealthWatch& operator=(const HealthWatch&) = delete;

  void Stop();

 private:
  void Run();

  const ThreadPool* pool_;
  grpc::Server* server_;
  const std::chrono::milliseconds grace_, period_;
  std::mutex mu_;
  std::condition_variable cv_;
  bool stopping_ = false;  // guarded by mu_
  std::thread thread_;
};

}  // namespace mugshot::server
