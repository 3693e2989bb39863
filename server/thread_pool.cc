#include "thread_pool.h"

#include <algorithm>
#include <utility>

namespace mugshot::server {

ThreadPool::ThreadPool(std::size_t workers, std::size_t queue_limit)
    : queue_limit_(std::max<std::size_t>(queue_limit, 1)) {
  workers = std::max<std::size_t>(workers, 1);
  threads_.reserve(workers);
  for (std::size_t i = 0; i < workers; ++i) {
    threads_.emplace_back([this] { Run(); });
  }
}

ThreadPool::~ThreadPool() { Shutdown(); }

bool ThreadPool::TrySubmit(std::function<void()> job, std::size_t* queued,
                           Deadline deadline) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (stopping_ || queue_.size() >= queue_limit_) {
      if (queued != nullptr) *queued = queue_.size();
      return false;
    }
    queue_.push_back({std::move(job), deadline});
  }
  cv_.notify_one();
  return true;
}

void ThreadPool::Shutdown() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (stopping_ && threads_.empty()) return;
    stopping_ = true;
  }
  cv_.notify_all();
  for (auto& t : threads_) {
    if (t.joinable()) t.join();
  }
  threads_.clear();
}

std::size_t ThreadPool::queued() const {
  std::lock_guard<std::mutex> lock(mu_);
  return queue_.size();
}

std::size_t ThreadPool::PastDeadline(Deadline now,
                                     std::chrono::milliseconds grace) const {
  std::lock_guard<std::mutex> lock(mu_);
  // deadline < now - grace, written so that Deadline::max() cannot overflow.
  const Deadline limit = now - grace;
  std::size_t n = 0;
  for (const Deadline d : running_deadlines_) {
    if (!(d < limit)) break;  // ascending
    ++n;
  }
  return n;
}

std::size_t ThreadPool::idle() const {
  std::lock_guard<std::mutex> lock(mu_);
  if (stopping_) return 0;
  const std::size_t taken = running_ + queue_.size();
  return taken >= threads_.size() ? 0 : threads_.size() - taken;
}

void ThreadPool::Run() {
  for (;;) {
    std::function<void()> job;
    std::multiset<Deadline>::iterator deadline;
    {
      std::unique_lock<std::mutex> lock(mu_);
      cv_.wait(lock, [this] { return stopping_ || !queue_.empty(); });
      // Drain before exiting: every accepted job owns a gRPC reactor that
      // must be finished, or server shutdown would hang.
      if (queue_.empty()) return;
      job = std::move(queue_.front().run);
      deadline = running_deadlines_.insert(queue_.front().deadline);
      queue_.pop_front();
      ++running_;
    }
    job();
    job = nullptr;  // the job's captures die before it stops counting
    std::lock_guard<std::mutex> lock(mu_);
    running_deadlines_.erase(deadline);
    --running_;
  }
}

}  // namespace mugshot::server
