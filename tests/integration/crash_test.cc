// Crash safety (issue 6): a real mugshotd with a real SQLite file takes a
// bulk upload - two threads of unary AddView calls plus one AddViews stream -
// and is SIGKILLed after a random delay (fixed-seed mt19937 per iteration).
// The AddViews protocol acknowledges only at the end of the stream (the
// summary), so a view counts as acknowledged only when its unary AddView
// returned OK or its stream finished OK. After every kill the test checks,
// from outside the server and then through a restarted one:
//   - every acknowledged view is present, under its object;
//   - no partial view (complete vfh/colour/cluster blobs) and no object
//     without views (the schema deletes an object with its last view);
//   - PRAGMA integrity_check == "ok", no foreign-key violations;
//   - the restarted server's index matches the file: GetInfo/ListObjects
//     counts equal the SQLite counts, and Classify of an acknowledged view
//     finds it, returns its object and only candidates that exist in the
//     file (as many as the file holds, up to k).
// MUGSHOT_CRASH_ITERATIONS raises the iteration count (default 8).
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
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

struct Ack {
  int64_t view_id;
  std::string object;
  Shape shape;
  uint32_t seed;
};

// Acknowledged views, shared by the uploader threads.
class AckLog {
 public:
  void Add(Ack a) {
    std::lock_guard<std::mutex> lock(mu_);
    acks_.push_back(std::move(a));
  }
  std::vector<Ack> All() const {
    std::lock_guard<std::mutex> lock(mu_);
    return acks_;
  }

 private:
  mutable std::mutex mu_;
  std::vector<Ack> acks_;
};

int Iterations() {
  if (const char* e = std::getenv("MUGSHOT_CRASH_ITERATIONS"); e && *e) {
    return std::max(1, std::atoi(e));
  }
  return 8;
}

DbSnapshot Snapshot(const fs::path& db) {
  const DescriptorOptions defaults;
  return ReadDb(db.string(), int64_t{kVfhBins} * 4,
                int64_t{3} * defaults.color_bins * 4, kMinClusterPoints);
}

// Asserts the invariants that must hold whatever the moment of the kill.
void ExpectConsistent(const DbSnapshot& s, const std::vector<Ack>& acks,
                      const std::string& when) {
  ASSERT_TRUE(s.opened && s.error.empty()) << when << ": " << s.error;
  EXPECT_EQ(s.integrity, "ok") << when;
  EXPECT_EQ(s.foreign_key_problems, 0) << when;
  EXPECT_EQ(s.empty_objects, 0) << when << ": objects without views";
  EXPECT_TRUE(s.partial.empty())
      << when << ": " << s.partial.size() << " partial views, first "
      << s.partial.front();
  EXPECT_EQ(static_cast<int64_t>(s.view_object.size()), s.views) << when;
  int lost = 0;
  for (const Ack& a : acks) {
    auto it = s.view_object.find(a.view_id);
    if (it == s.view_object.end() || it->second != a.object) {
      if (++lost <= 5) {
        ADD_FAILURE() << when << ": acknowledged view " << a.view_id << " of '"
                      << a.object << "' is "
                      << (it == s.view_object.end() ? "missing"
                                                    : "under " + it->second);
      }
    }
  }
  EXPECT_EQ(lost, 0) << when << ": acknowledged views lost";
}

TEST(CrashTest, SigkillDuringBulkUploadLosesNoAcknowledgedView) {
  TempDir tmp;
  ASSERT_FALSE(tmp.path().empty());
  ASSERT_TRUE(fs::exists(MugshotdPath())) << MugshotdPath() << " not built";
  const fs::path db = tmp.path() / "crash.db";
  const int iterations = Iterations();
  AckLog acks;

  ServerProcess server;
  ASSERT_TRUE(server.Start(db, {"--workers", "2"})) << server.log();
  int kills = 0;
  for (int it = 0; it < iterations; ++it) {
    SCOPED_TRACE("iteration " + std::to_string(it));
    std::unique_ptr<Client> c = Client::Create(server.address());
    std::atomic<bool> killed{false};
    std::atomic<int> unexpected{0};
    std::vector<std::thread> threads;
    // Seeds never repeat across iterations, so every upload is new content.
    const uint32_t base = static_cast<uint32_t>(it) * 100000u;
    for (uint32_t t = 0; t < 2; ++t) {
      threads.emplace_back([&, t] {
        for (uint32_t j = 0;; ++j) {
          const uint32_t seed = base + t * 10000u + j;
          const Shape shape = kShapes[(j + t) % 3];
          const std::string object = ShapeName(shape);
          client::CallOptions call;
          call.timeout = std::chrono::milliseconds(60'000);
          StatusOr<client::AddViewResult> r =
              c->AddView(object, ClusterOf(shape, seed), {}, call);
          if (!r.ok()) {
            if (!killed.load()) {
              ++unexpected;
              ADD_FAILURE() << "AddView failed with the server up: "
                            << r.status();
            }
            return;
          }
          EXPECT_TRUE(r->created) << "seed " << seed;
          acks.Add({r->view_id, object, shape, seed});
        }
      });
    }
    threads.emplace_back([&] {
      for (uint32_t stream = 0;; ++stream) {
        const uint32_t first = base + 50000u + stream * 100u;
        std::vector<Ack> pending;
        uint32_t j = 0;
        auto next = [&](client::ViewUpload* out) {
          if (j == 25) return false;
          const Shape shape = kShapes[j % 3];
          const uint32_t seed = first + j++;
          out->object = ShapeName(shape);
          out->cloud = ClusterOf(shape, seed);
          pending.push_back({0, out->object, shape, seed});
          return true;
        };
        client::CallOptions call;
        call.timeout = std::chrono::milliseconds(120'000);
        StatusOr<client::BulkResult> r = c->AddViews(next, {}, call);
        if (!r.ok()) {
          if (!killed.load()) {
            ++unexpected;
            ADD_FAILURE() << "AddViews failed with the server up: "
                          << r.status();
          }
          return;
        }
        EXPECT_EQ(r->failed, 0u) << (r->errors.empty() ? "" : r->errors[0]);
        if (r->view_ids.size() != pending.size()) {
          ADD_FAILURE() << "stream summary has " << r->view_ids.size()
                        << " ids for " << pending.size() << " views";
          return;
        }
        for (size_t i = 0; i < pending.size(); ++i) {
          if (r->view_ids[i] == 0) continue;
          pending[i].view_id = r->view_ids[i];
          acks.Add(pending[i]);
        }
      }
    });

    std::mt19937 rng(1234u + static_cast<uint32_t>(it));
    const int delay_ms = std::uniform_int_distribution<int>(150, 1500)(rng);
    std::this_thread::sleep_for(std::chrono::milliseconds(delay_ms));
    killed = true;
    server.Kill();
    ++kills;
    for (std::thread& t : threads) t.join();
    ASSERT_EQ(unexpected.load(), 0) << server.log();
    c.reset();

    const std::vector<Ack> acked = acks.All();
    // 1. The file as the kill left it (WAL and all), before any recovery.
    const DbSnapshot crashed = Snapshot(db);
    ExpectConsistent(crashed, acked, "after SIGKILL");

    // 2. A restarted server must serve exactly what the file holds.
    ASSERT_TRUE(server.Start(db, {"--workers", "2"})) << server.log();
    c = Client::Create(server.address());
    StatusOr<client::Info> info = c->GetInfo();
    ASSERT_TRUE(info.ok()) << info.status();
    EXPECT_EQ(static_cast<int64_t>(info->view_count), crashed.views);
    EXPECT_EQ(static_cast<int64_t>(info->object_count), crashed.objects);
    StatusOr<std::vector<client::ObjectInfo>> list = c->ListObjects();
    ASSERT_TRUE(list.ok()) << list.status();
    std::map<std::string, int64_t> listed;
    for (const client::ObjectInfo& o : *list) listed[o.name] = o.view_count;
    EXPECT_EQ(listed, crashed.view_counts);

    // The in-memory index: the newest acknowledged view is found as itself,
    // under its object, among candidates that all exist in the file.
    if (!acked.empty()) {
      const Ack& probe = *std::max_element(
          acked.begin(), acked.end(),
          [](const Ack& a, const Ack& b) { return a.view_id < b.view_id; });
      client::ClassifyOptions opt;
      opt.disable_unknown = true;
      opt.k = static_cast<uint32_t>(std::min<int64_t>(100, crashed.views));
      StatusOr<client::ClassifyResult> r =
          c->Classify(ClusterOf(probe.shape, probe.seed), opt);
      ASSERT_TRUE(r.ok()) << r.status() << server.log();
      ASSERT_EQ(r->objects.size(), 1u);
      const client::ObjectResult& o = r->objects[0];
      EXPECT_EQ(o.best_label, probe.object);
      EXPECT_EQ(o.candidates.size(), opt.k);
      bool found = false;
      for (const client::Candidate& cand : o.candidates) {
        found = found || cand.view_id == probe.view_id;
        auto at = crashed.view_object.find(cand.view_id);
        EXPECT_TRUE(at != crashed.view_object.end() &&
                    at->second == cand.object)
            << "index holds view " << cand.view_id << " of '" << cand.object
            << "', the file does not";
      }
      EXPECT_TRUE(found) << "acknowledged view " << probe.view_id
                         << " is not in the index";
    }
    std::cout << "[crash] iteration " << it << ": killed after " << delay_ms
              << " ms, " << acked.size() << " acknowledged so far, "
              << crashed.views << " views in the file\n";
    if (::testing::Test::HasFatalFailure()) return;
  }
  // A clean stop must leave the same, intact file.
  EXPECT_EQ(server.Stop(), 0) << server.log();
  const std::vector<Ack> acked = acks.All();
  const DbSnapshot final_state = Snapshot(db);
  ExpectConsistent(final_state, acked, "after the final clean stop");
  EXPECT_GT(acked.size(), 0u);
  const bool clean = !::testing::Test::HasFailure();
  std::cout << "[figure] crash: " << kills << " kill iterations, "
            << acked.size() << " acknowledged views, "
            << (clean ? "0 lost" : "FAILURES (see above)") << " ("
            << final_state.views << " views in the file)\n";
}

}  // namespace
}  // namespace mugshot::testing
