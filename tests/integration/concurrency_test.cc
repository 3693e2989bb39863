// Concurrency (issue 6): one real mugshotd; several client threads run
// Classify (and ListObjects) continuously while others AddView and
// DeleteObject the same three objects. Everything is bounded by call counts
// and fixed seeds, never by time; the deleter paces itself on the adders'
// progress so that deletes land in the middle of the writes.
// Checks: every call returns OK or the code its race allows (Classify:
// FAILED_PRECONDITION when every object was just deleted; DeleteObject:
// NOT_FOUND for an object deleted a moment ago) and never INTERNAL or
// anything else; the server survives and exits cleanly (under TSan a race
// report makes it exit non-zero); at the end ListObjects equals the SQLite
// file and the in-memory index holds exactly the file's views.
// Run it against the TSan mugshotd (build-tsan) to check for races.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <map>
#include <mutex>
#include <random>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "mugshot/client/client.h"
#include "mugshot/core/descriptor.h"
#include "mugshot/core/descriptors.h"
#include "reliability_util.h"
#include "server_process.h"

namespace mugshot::testing {
namespace {

namespace fs = std::filesystem;
using client::Client;

constexpr Shape kShapes[] = {Shape::kCylinder, Shape::kBox, Shape::kSphere};
constexpr int kClassifyThreads = 3;
constexpr int kClassifyCalls = 16;  // per thread
constexpr int kAddThreads = 2;
constexpr int kAddCalls = 14;  // per thread
constexpr int kDeletes = 8;

// Status codes seen per method, shared by the client threads.
class CodeLog {
 public:
  void Record(const std::string& method, StatusCode code) {
    std::lock_guard<std::mutex> lock(mu_);
    ++codes_[method][code];
  }
  std::map<std::string, std::map<StatusCode, int>> Get() const {
    std::lock_guard<std::mutex> lock(mu_);
    return codes_;
  }

 private:
  mutable std::mutex mu_;
  std::map<std::string, std::map<StatusCode, int>> codes_;
};

TEST(ConcurrencyTest, ClassifyWhileAddingAndDeletingTheSameObjects) {
  TempDir tmp;
  ASSERT_FALSE(tmp.path().empty());
  ASSERT_TRUE(fs::exists(MugshotdPath())) << MugshotdPath() << " not built";
  const fs::path db = tmp.path() / "concurrency.db";
  ServerProcess server;
  ASSERT_TRUE(server.Start(db, {"--workers", "4"})) << server.log();
  std::unique_ptr<Client> c = Client::Create(server.address());
  client::CallOptions call;
  call.timeout = std::chrono::milliseconds(300'000);  // sanitizer builds

  // Two views of each object to start with.
  for (uint32_t seed = 1; seed <= 2; ++seed) {
    for (Shape s : kShapes) {
      StatusOr<client::AddViewResult> r =
          c->AddView(ShapeName(s), ClusterOf(s, seed), {}, call);
      ASSERT_TRUE(r.ok()) << r.status() << server.log();
    }
  }

  CodeLog log;
  std::atomic<int> adds_done{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < kClassifyThreads; ++t) {
    threads.emplace_back([&, t] {
      std::mt19937 rng(100u + static_cast<uint32_t>(t));
      for (int i = 0; i < kClassifyCalls; ++i) {
        const Shape s = kShapes[rng() % 3];
        if (i % 4 == 3) {
          StatusOr<std::vector<client::ObjectInfo>> l = c->ListObjects(call);
          log.Record("ListObjects", l.status().code());
          continue;
        }
        StatusOr<client::ClassifyResult> r =
            c->Classify(ClusterOf(s, 1000u + rng() % 1000u), {}, call);
        log.Record("Classify", r.status().code());
        if (r.ok()) {
          EXPECT_EQ(r->objects.size(), 1u);
          for (const client::ObjectResult& o : r->objects) {
            EXPECT_TRUE(o.label == "can" || o.label == "box" ||
                        o.label == "ball" || o.label == "unknown")
                << o.label;
          }
        }
      }
    });
  }
  for (int t = 0; t < kAddThreads; ++t) {
    threads.emplace_back([&, t] {
      std::mt19937 rng(200u + static_cast<uint32_t>(t));
      for (int i = 0; i < kAddCalls; ++i) {
        const Shape s = kShapes[rng() % 3];
        const uint32_t seed = 10000u * (t + 1) + static_cast<uint32_t>(i);
        StatusOr<client::AddViewResult> r =
            c->AddView(ShapeName(s), ClusterOf(s, seed), {}, call);
        log.Record("AddView", r.status().code());
        ++adds_done;
      }
    });
  }
  threads.emplace_back([&] {
    std::mt19937 rng(300u);
    for (int i = 0; i < kDeletes; ++i) {
      // Paced by progress, not time: delete i waits for ~3 more adds.
      const int want = std::min(3 * i + 1, kAddThreads * kAddCalls);
      while (adds_done.load() < want) std::this_thread::yield();
      const Shape s = kShapes[rng() % 3];
      StatusOr<uint32_t> r = c->DeleteObject(ShapeName(s), call);
      log.Record("DeleteObject", r.status().code());
      // An immediate repeat is NOT_FOUND unless an adder re-created the
      // object in between; both outcomes are allowed.
      if (i % 2 == 1) {
        StatusOr<uint32_t> again = c->DeleteObject(ShapeName(s), call);
        log.Record("DeleteObject", again.status().code());
      }
    }
  });
  for (std::thread& t : threads) t.join();

  const std::map<std::string, std::set<StatusCode>> allowed = {
      {"Classify", {StatusCode::kOk, StatusCode::kFailedPrecondition}},
      {"ListObjects", {StatusCode::kOk}},
      {"AddView", {StatusCode::kOk}},
      {"DeleteObject", {StatusCode::kOk, StatusCode::kNotFound}},
  };
  int calls = 0;
  std::string summary;
  for (const auto& [method, codes] : log.Get()) {
    summary += " " + method + "{";
    for (const auto& [code, n] : codes) {
      calls += n;
      summary += std::string(StatusCodeName(code)) + ":" + std::to_string(n) +
                 " ";
      EXPECT_TRUE(allowed.at(method).count(code))
          << method << " returned " << StatusCodeName(code) << " " << n
          << " times";
    }
    summary.back() = '}';
  }
  const int expected_calls = kClassifyThreads * kClassifyCalls +
                             kAddThreads * kAddCalls + kDeletes + kDeletes / 2;
  EXPECT_EQ(calls, expected_calls);
  EXPECT_EQ(log.Get()["AddView"][StatusCode::kOk], kAddThreads * kAddCalls);

  // The server survived; what it lists is what the file holds.
  StatusOr<client::HealthStatus> health = c->CheckHealth();
  ASSERT_TRUE(health.ok()) << health.status() << server.log();
  EXPECT_EQ(*health, client::HealthStatus::kServing);
  StatusOr<std::vector<client::ObjectInfo>> list = c->ListObjects(call);
  ASSERT_TRUE(list.ok()) << list.status();
  std::map<std::string, int64_t> listed;
  for (const client::ObjectInfo& o : *list) listed[o.name] = o.view_count;
  const DescriptorOptions defaults;
  const DbSnapshot file =
      ReadDb(db.string(), int64_t{kVfhBins} * 4,
             int64_t{3} * defaults.color_bins * 4, kMinClusterPoints);
  ASSERT_TRUE(file.opened && file.error.empty()) << file.error;
  EXPECT_EQ(file.integrity, "ok");
  EXPECT_EQ(file.empty_objects, 0);
  EXPECT_TRUE(file.partial.empty());
  EXPECT_EQ(listed, file.view_counts);
  StatusOr<client::Info> info = c->GetInfo(call);
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_EQ(static_cast<int64_t>(info->view_count), file.views);

  // The index holds exactly the file's views: with k = every view, the
  // candidates are all of them (k <= 100 holds: at most 34 views exist).
  client::ClassifyOptions all;
  all.disable_unknown = true;
  all.k = static_cast<uint32_t>(file.views);
  StatusOr<client::ClassifyResult> r =
      c->Classify(ClusterOf(Shape::kBox, 7), all, call);
  if (file.views == 0) {
    EXPECT_EQ(r.status().code(), StatusCode::kFailedPrecondition);
  } else {
    ASSERT_TRUE(r.ok()) << r.status();
    ASSERT_EQ(r->objects.size(), 1u);
    std::map<int64_t, std::string> indexed;
    for (const client::Candidate& cand : r->objects[0].candidates) {
      indexed[cand.view_id] = cand.object;
    }
    EXPECT_EQ(indexed, file.view_object);
  }

  c.reset();
  EXPECT_EQ(server.Stop(), 0) << server.log();
  EXPECT_EQ(server.log().find("ThreadSanitizer"), std::string::npos)
      << server.log();
  std::cout << "[figure] concurrency: " << calls << " calls from "
            << kClassifyThreads + kAddThreads + 1
            << " threads, codes:" << summary << "; " << file.views
            << " views left, index == file\n";
}

}  // namespace
}  // namespace mugshot::testing
