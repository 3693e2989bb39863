#include "health_watch.h"

#include <grpcpp/health_check_service_interface.h>
#include <spdlog/spdlog.h>

namespace mugshot::server {

HealthWatch::HealthWatch(const ThreadPool* pool, grpc::Server* server,
                         std::chrono::milliseconds grace,
                         std::chrono::milliseconds period)
    : pool_(pool), server_(server), grace_(grace), period_(period) {
  thread_ = std::thread([this] { Run(); });
}

HealthWatch::~HealthWatch() { Stop(); }

void HealthWatch::Stop() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stopping_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void HealthWatch::Run() {
  bool serving = true;
  std::unique_lock<std::mutex> lock(mu_);
  while (!cv_.wait_for(lock, period_, [this] { return stopping_; })) {
    const std::size_t stuck =
        pool_->PastDeadline(std::chrono::system_clock::now(), grace_);
    const bool now_serving = stuck < pool_->workers();
    if (now_serving == serving) continue;
    serving = now_serving;
    if (auto* health = server_->GetHealthCheckService()) {
      health->SetServingStatus(serving);
    }
    if (serving) {
      spdlog::warn("health: SERVING again (a worker is free)");
    } else {
      spdlog::error(
          "health: NOT_SERVING: all {} workers run calls whose deadline "
          "passed more than {} ms ago",
          pool_->workers(), grace_.count());
    }
  }
}

}  // namespace mugshot::server
