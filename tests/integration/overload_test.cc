// Overload (issue 6): mugshotd with one worker and a queue of two is flooded
// by 32 threads, each sending heavy VGA scene frames with a short deadline.
// Checks: every call is OK, RESOURCE_EXHAUSTED (the queue is full) or
// DEADLINE_EXCEEDED (the deadline passed, queued or running) - nothing
// else; the server's resident memory (VmRSS, sampled every 20 ms) stays
// under kRssCapBytes; refusals come before their deadline, and the flood
// ends within one thread's deadlines (bounds the design sets, not
// performance claims); afterwards a normal Classify and the health check
// succeed. Latencies and the peak RSS are printed.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "mugshot/client/client.h"
#include "reliability_util.h"
#include "server_process.h"
#include "synthetic.h"

namespace mugshot::testing {
namespace {

namespace fs = std::filesystem;
using client::Client;
using Clock = std::chrono::steady_clock;

constexpr int kThreads = 32;
constexpr int kCallsPerThread = 3;
constexpr std::chrono::milliseconds kDeadline{1500};
constexpr int64_t kRssCapBytes = int64_t{1} << 30;  // 1 GiB

// VmRSS of a process in bytes, or -1 when it cannot be read.
int64_t RssBytes(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("VmRSS:", 0) == 0) {
      return std::atoll(line.c_str() + 6) * 1024;  // "VmRSS:  1234 kB"
    }
  }
  return -1;
}

client::CloudInput VgaScene() {
  SyntheticFrame f = MakeSceneFrame(640, 480);
  client::RgbdInput in;
  in.depth = std::move(f.depth);
  in.color = std::move(f.color);
  in.intrinsics = f.intrinsics;
  in.depth_unit_m = f.depth_unit_m;
  in.color_encoding = client::ColorEncoding::kPng;
  client::CloudInput cloud;
  cloud.data = std::move(in);
  cloud.kind = client::CloudKind::kScene;
  return cloud;
}

double Ms(Clock::duration d) {
  return std::chrono::duration<double, std::milli>(d).count();
}

TEST(OverloadTest, FloodIsRefusedQuicklyMemoryStaysBoundedAndServerRecovers) {
  TempDir tmp;
  ASSERT_FALSE(tmp.path().empty());
  ASSERT_TRUE(fs::exists(MugshotdPath())) << MugshotdPath() << " not built";
  ServerProcess server;
  ASSERT_TRUE(server.Start(tmp.path() / "overload.db",
                           {"--workers", "1", "--queue-limit", "2"}))
      << server.log();
  std::unique_ptr<Client> c = Client::Create(server.address());
  client::CallOptions slow;
  slow.timeout = std::chrono::milliseconds(300'000);  // sanitizer builds
  for (uint32_t seed = 1; seed <= 2; ++seed) {
    for (Shape s : {Shape::kCylinder, Shape::kBox, Shape::kSphere}) {
      StatusOr<client::AddViewResult> r =
          c->AddView(ShapeName(s), ClusterOf(s, seed), {}, slow);
      ASSERT_TRUE(r.ok()) << r.status() << server.log();
    }
  }
  const client::CloudInput scene = VgaScene();
  // One call alone, for scale (and to warm the calibration cache).
  const auto single_t0 = Clock::now();
  StatusOr<client::ClassifyResult> single = c->Classify(scene, {}, slow);
  const double single_ms = Ms(Clock::now() - single_t0);
  ASSERT_TRUE(single.ok()) << single.status() << server.log();
  std::cout << "[overload] one VGA Classify alone: " << single_ms << " ms\n";
  const int64_t rss_before = RssBytes(server.pid());
  ASSERT_GT(rss_before, 0);

  std::atomic<bool> flooding{true};
  std::atomic<int64_t> peak_rss{rss_before};
  std::thread sampler([&] {
    while (flooding.load()) {
      const int64_t rss = RssBytes(server.pid());
      int64_t seen = peak_rss.load();
      while (rss > seen && !peak_rss.compare_exchange_weak(seen, rss)) {
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
  });

  std::mutex mu;
  std::map<StatusCode, int> codes;
  std::map<StatusCode, double> max_ms;
  std::vector<std::thread> threads;
  const auto t0 = Clock::now();
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&] {
      client::CallOptions call;
      call.timeout = kDeadline;
      for (int i = 0; i < kCallsPerThread; ++i) {
        const auto start = Clock::now();
        StatusOr<client::ClassifyResult> r = c->Classify(scene, {}, call);
        const double ms = Ms(Clock::now() - start);
        std::lock_guard<std::mutex> lock(mu);
        ++codes[r.status().code()];
        max_ms[r.status().code()] = std::max(max_ms[r.status().code()], ms);
      }
    });
  }
  for (std::thread& t : threads) t.join();
  const double flood_ms = Ms(Clock::now() - t0);
  flooding = false;
  sampler.join();

  std::string seen;
  int refused = 0;
  for (const auto& [code, n] : codes) {
    seen += std::string(" ") + StatusCodeName(code) + ":" + std::to_string(n) +
            " (slowest " + std::to_string(static_cast<int>(max_ms[code])) +
            " ms)";
    EXPECT_TRUE(code == StatusCode::kOk ||
                code == StatusCode::kResourceExhausted ||
                code == StatusCode::kDeadlineExceeded)
        << StatusCodeName(code) << " x" << n;
    if (code != StatusCode::kOk) refused += n;
  }
  // 32 concurrent calls against 1 worker + 2 queue slots: most are refused.
  EXPECT_GT(codes[StatusCode::kResourceExhausted], 0);
  EXPECT_GT(refused, kThreads * kCallsPerThread / 2);
  // Refused quickly: a full queue answers at once, not when the deadline
  // has passed (the slowest refusal includes the client's own encoding of
  // the frame, 32 threads on this machine's cores).
  EXPECT_LT(max_ms[StatusCode::kResourceExhausted], Ms(kDeadline))
      << "refusals waited for their deadline";
  // Each thread's calls run one after another and each ends by its own
  // deadline, so the flood ends within one thread's deadlines (plus a
  // second per call for encoding and the connection).
  EXPECT_LT(flood_ms, (Ms(kDeadline) + 1000.0) * kCallsPerThread);
  EXPECT_LT(peak_rss.load(), kRssCapBytes);

  // Recovery: the server answers normally once the flood is over.
  StatusOr<client::HealthStatus> health = c->CheckHealth();
  ASSERT_TRUE(health.ok()) << health.status() << server.log();
  EXPECT_EQ(*health, client::HealthStatus::kServing);
  // The backlog the flood left (at most one running call per worker plus
  // queue-limit queued ones, which are dropped unrun once their deadline
  // has passed) drains first; until then refusal is still the right answer.
  const auto drain_t0 = Clock::now();
  int busy_retries = 0;
  StatusOr<client::ClassifyResult> after = c->Classify(scene, {}, slow);
  while (after.status().code() == StatusCode::kResourceExhausted &&
         busy_retries < 200) {
    ++busy_retries;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    after = c->Classify(scene, {}, slow);
  }
  const double recover_ms = Ms(Clock::now() - drain_t0);
  ASSERT_TRUE(after.ok()) << after.status() << server.log();
  EXPECT_EQ(after->objects.size(), 1u);
  StatusOr<client::ClassifyResult> cluster =
      c->Classify(ClusterOf(Shape::kBox, 9), {}, slow);
  ASSERT_TRUE(cluster.ok()) << cluster.status();
  const int64_t rss_after = RssBytes(server.pid());
  c.reset();
  EXPECT_EQ(server.Stop(), 0) << server.log();
  // Queued calls whose deadline passed before a worker was free are
  // answered without doing the work (server/service.cc, Abandoned()).
  const std::string log = server.log();
  int skipped = 0;
  for (size_t at = log.find("expired while the request was queued");
       at != std::string::npos;
       at = log.find("expired while the request was queued", at + 1)) {
    ++skipped;
  }

  std::cout << "[figure] overload: --workers 1 --queue-limit 2, " << kThreads
            << " threads x " << kCallsPerThread << " VGA Classify, deadline "
            << kDeadline.count() << " ms (one call alone: "
            << static_cast<int>(single_ms) << " ms); codes:" << seen << "; flood "
            << static_cast<int>(flood_ms) << " ms\n"
            << "[figure] overload peak RSS: " << (peak_rss.load() >> 20)
            << " MiB (cap " << (kRssCapBytes >> 20) << " MiB; before "
            << (rss_before >> 20) << " MiB, after " << (rss_after >> 20)
            << " MiB); " << skipped
            << " queued calls dropped unrun after their deadline; recovered: "
               "Health SERVING, Classify OK after "
            << busy_retries << " busy retries (" << static_cast<int>(recover_ms)
            << " ms)\n";
}

}  // namespace
}  // namespace mugshot::testing
