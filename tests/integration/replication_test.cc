// Read replicas end to end: a writer mugshotd and a replica mugshotd
// (--replica-of) on loopback, each with its own SQLite file, driven through
// mugshot::client::Client. Visibility waits poll with a bound (kVisible);
// the lag figure is printed, never asserted.
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "mugshot/client/client.h"
#include "mugshot/v1/mugshot.grpc.pb.h"
#include "client_views.h"
#include "server_process.h"

namespace mugshot::client {
namespace {

using ::mugshot::testing::ServerProcess;
using ::mugshot::testing::Shape;
using ::mugshot::testing::ShapeName;
using ::mugshot::testing::SyntheticView;
using ::mugshot::testing::TempDir;
using Clock = std::chrono::steady_clock;

// How long a committed write may take to show on a connected replica.
constexpr std::chrono::milliseconds kVisible{5000};
// A replica reconnects with backoff up to 5 s after its writer comes back.
constexpr std::chrono::milliseconds kReconnect{15000};

CloudInput Cluster(Shape shape, uint32_t seed) {
  return ::mugshot::testing::ClusterOf(shape, seed);
}

// Polls pred every 5 ms; the milliseconds it took, or -1 on timeout.
double WaitFor(const std::function<bool()>& pred,
               std::chrono::milliseconds timeout) {
  const auto t0 = Clock::now();
  while (Clock::now() - t0 < timeout) {
    if (pred()) {
      return std::chrono::duration<double, std::milli>(Clock::now() - t0)
          .count();
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return pred() ? 0.0 : -1.0;
}

std::map<std::string, uint32_t> ViewCounts(const Client& c) {
  std::map<std::string, uint32_t> out;
  auto list = c.ListObjects();
  if (!list.ok()) {
    out["<error: " + list.status().ToString() + ">"] = 0;
    return out;
  }
  for (const ObjectInfo& o : *list) out[o.name] = o.view_count;
  return out;
}

uint64_t ViewCount(const Client& c) {
  auto info = c.GetInfo();
  return info.ok() ? info->view_count : ~0ull;
}

class ReplicationTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_FALSE(tmp_.path().empty());
    writer_db_ = tmp_.path() / "writer.db";
    replica_db_ = tmp_.path() / "replica.db";
  }
  void TearDown() override {
    wc_.reset();
    rc_.reset();
    if (replica_.running()) EXPECT_EQ(replica_.Stop(), 0) << replica_.log();
    if (writer_.running()) EXPECT_EQ(writer_.Stop(), 0) << writer_.log();
  }

  // port 0: a free one; else that port (a restarted writer keeps its
  // address so the replica finds it again).
  void StartWriter(int port = 0) {
    std::vector<std::string> extra;
    if (port != 0) extra = {"--listen", "127.0.0.1:" + std::to_string(port)};
    ASSERT_TRUE(writer_.Start(writer_db_, extra)) << writer_.log();
    wc_ = Client::Create(writer_.address());
  }
  void StartReplica() {
    ASSERT_TRUE(replica_.Start(replica_db_, {"--replica-of", writer_address_}))
        << replica_.log();
    rc_ = Client::Create(replica_.address());
  }
  bool ReplicaConnected() {
    auto info = rc_->GetInfo();
    return info.ok() && info->replica.has_value() && info->replica->connected;
  }
  void ExpectSameClassification(const CloudInput& probe,
                                const std::string& want) {
    ClassifyOptions opts;
    opts.disable_unknown = true;
    auto w = wc_->Classify(probe, opts);
    auto r = rc_->Classify(probe, opts);
    ASSERT_TRUE(w.ok()) << w.status();
    ASSERT_TRUE(r.ok()) << r.status() << replica_.log();
    ASSERT_EQ(w->objects.size(), 1u);
    ASSERT_EQ(r->objects.size(), 1u);
    EXPECT_EQ(w->objects[0].label, want);
    EXPECT_EQ(r->objects[0].label, w->objects[0].label);
    EXPECT_EQ(r->objects[0].confidence, w->objects[0].confidence);
    const auto& wc = w->objects[0].candidates;
    const auto& rcand = r->objects[0].candidates;
    ASSERT_EQ(rcand.size(), wc.size());
    for (size_t i = 0; i < wc.size(); ++i) {
      // Same view ids and bit-identical distances: the replica holds the
      // writer's descriptors, not recomputed ones.
      EXPECT_EQ(rcand[i].view_id, wc[i].view_id) << i;
      EXPECT_EQ(rcand[i].object, wc[i].object) << i;
      EXPECT_EQ(rcand[i].vfh_distance, wc[i].vfh_distance) << i;
      EXPECT_EQ(rcand[i].score, wc[i].score) << i;
    }
  }

  TempDir tmp_;
  std::filesystem::path writer_db_, replica_db_;
  ServerProcess writer_, replica_;
  std::string writer_address_;
  std::unique_ptr<Client> wc_, rc_;
};

TEST_F(ReplicationTest, FollowsTheWriterThroughRestarts) {
  StartWriter();
  writer_address_ = writer_.address();
  const int writer_port = writer_.port();
  StartReplica();
  ASSERT_GE(WaitFor([&] { return ReplicaConnected(); }, kVisible), 0)
      << replica_.log();

  // --- adds: each becomes visible on the replica; the lag is measured.
  std::vector<double> lags;
  std::map<std::string, std::vector<int64_t>> ids;
  uint64_t expected = 0;
  for (uint32_t seed = 1; seed <= 4; ++seed) {
    for (Shape s : {Shape::kCylinder, Shape::kBox}) {
      auto added = wc_->AddView(ShapeName(s), Cluster(s, seed));
      ASSERT_TRUE(added.ok()) << added.status() << writer_.log();
      ASSERT_TRUE(added->created);
      ids[ShapeName(s)].push_back(added->view_id);
      ++expected;
      const double ms =
          WaitFor([&] { return ViewCount(*rc_) == expected; }, kVisible);
      ASSERT_GE(ms, 0) << "view " << expected << " not on the replica within "
                       << kVisible.count() << " ms\n"
                       << replica_.log();
      lags.push_back(ms);
    }
  }
  std::sort(lags.begin(), lags.end());
  std::printf(
      "[figure] replication lag: %.0f ms (median of %zu adds, "
      "max %.0f ms; AddView return to replica GetInfo)\n",
      lags[lags.size() / 2], lags.size(), lags.back());
  const std::map<std::string, uint32_t> both = {{"box", 4}, {"can", 4}};
  EXPECT_EQ(ViewCounts(*wc_), both);
  EXPECT_EQ(ViewCounts(*rc_), both);
  ExpectSameClassification(Cluster(Shape::kCylinder, 100), "can");
  ExpectSameClassification(Cluster(Shape::kBox, 101), "box");

  // --- deletes.
  ASSERT_TRUE(wc_->DeleteView(ids["box"][0]).ok());
  EXPECT_GE(WaitFor([&] { return ViewCount(*rc_) == 7; }, kVisible), 0);
  EXPECT_EQ(ViewCounts(*rc_),
            (std::map<std::string, uint32_t>{{"box", 3}, {"can", 4}}));
  auto deleted = wc_->DeleteObject("box");
  ASSERT_TRUE(deleted.ok()) << deleted.status();
  EXPECT_EQ(*deleted, 3u);
  EXPECT_GE(WaitFor([&] { return ViewCount(*rc_) == 4; }, kVisible), 0);
  const std::map<std::string, uint32_t> cans = {{"can", 4}};
  EXPECT_EQ(ViewCounts(*rc_), cans);

  // --- writes to the replica are refused and change nothing.
  const std::string refusal =
      "read replica of " + writer_address_ + "; send writes to the writer";
  auto add = rc_->AddView("ball", Cluster(Shape::kSphere, 7));
  EXPECT_EQ(add.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(add.status().message().find(refusal), std::string::npos)
      << add.status();
  auto bulk = rc_->AddViews(
      std::vector<ViewUpload>{{"ball", Cluster(Shape::kSphere, 8), {}}});
  EXPECT_EQ(bulk.status().code(), StatusCode::kFailedPrecondition)
      << bulk.status();
  EXPECT_EQ(rc_->DeleteObject("can").status().code(),
            StatusCode::kFailedPrecondition);
  EXPECT_EQ(rc_->DeleteView(ids["can"][0]).code(),
            StatusCode::kFailedPrecondition);
  EXPECT_EQ(ViewCounts(*rc_), cans);
  EXPECT_EQ(ViewCounts(*wc_), cans);

  // --- the writer dies: the replica keeps serving its last state.
  writer_.Kill();
  EXPECT_GE(WaitFor([&] { return !ReplicaConnected(); }, kVisible), 0);
  {
    ClassifyOptions opts;
    opts.disable_unknown = true;
    auto r = rc_->Classify(Cluster(Shape::kCylinder, 100), opts);
    ASSERT_TRUE(r.ok()) << r.status();
    ASSERT_EQ(r->objects.size(), 1u);
    EXPECT_EQ(r->objects[0].label, "can");
  }
  EXPECT_EQ(ViewCounts(*rc_), cans);
  auto down = rc_->GetInfo();
  ASSERT_TRUE(down.ok() && down->replica.has_value());
  EXPECT_FALSE(down->replica->connected);
  EXPECT_EQ(down->replica->writer, writer_address_);

  // --- the writer comes back on its address; new views reach the replica.
  StartWriter(writer_port);
  ASSERT_EQ(writer_.address(), writer_address_);
  for (uint32_t seed = 20; seed < 22; ++seed) {
    auto added = wc_->AddView("ball", Cluster(Shape::kSphere, seed));
    ASSERT_TRUE(added.ok()) << added.status();
  }
  const std::map<std::string, uint32_t> all = {{"ball", 2}, {"can", 4}};
  EXPECT_GE(WaitFor([&] { return ViewCount(*rc_) == 6; }, kReconnect), 0)
      << replica_.log();
  EXPECT_EQ(ViewCounts(*rc_), all);
  auto w_info = wc_->GetInfo();
  ASSERT_TRUE(w_info.ok());
  EXPECT_FALSE(w_info->replica.has_value());  // a writer has no replica state
  // 8 adds + 1 + 3 deletes + 2 adds.
  EXPECT_EQ(w_info->change_seq, 14u);
  EXPECT_GE(WaitFor(
                [&] {
                  auto i = rc_->GetInfo();
                  return i.ok() && i->replica && i->replica->connected &&
                         i->replica->applied_seq == 14 &&
                         i->replica->writer_seq == 14 &&
                         i->replica->lag_changes == 0;
                },
                kVisible),
            0);

  // --- the replica restarts: it resumes from its applied seq, no
  // duplicates, and follows on.
  rc_.reset();
  ASSERT_EQ(replica_.Stop(), 0) << replica_.log();
  StartReplica();
  ASSERT_GE(WaitFor([&] { return ReplicaConnected(); }, kVisible), 0)
      << replica_.log();
  EXPECT_EQ(ViewCounts(*rc_), all);
  EXPECT_EQ(ViewCount(*rc_), 6u);
  EXPECT_NE(
      replica_.log().find("following " + writer_address_ + " from seq 14"),
      std::string::npos)
      << replica_.log();
  auto again = wc_->AddView("ball", Cluster(Shape::kSphere, 22));
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_GE(WaitFor([&] { return ViewCount(*rc_) == 7; }, kVisible), 0);
  EXPECT_EQ(ViewCounts(*rc_),
            (std::map<std::string, uint32_t>{{"ball", 3}, {"can", 4}}));
  ExpectSameClassification(Cluster(Shape::kSphere, 102), "ball");
  auto r_info = rc_->GetInfo();
  ASSERT_TRUE(r_info.ok());
  EXPECT_EQ(r_info->change_seq, 15u);  // the replica's log mirrors the seqs
  // Both shut down cleanly (exit 0) with the stream open: TearDown.
}

TEST_F(ReplicationTest, RefusesToFollowIntoAForeignDatabase) {
  // replica.db first lives as a writer of its own and gets a view.
  {
    ServerProcess own;
    ASSERT_TRUE(own.Start(replica_db_)) << own.log();
    auto c = Client::Create(own.address());
    ASSERT_TRUE(c->AddView("mine", Cluster(Shape::kBox, 1)).ok());
    c.reset();
    ASSERT_EQ(own.Stop(), 0);
  }
  StartWriter();
  writer_address_ = writer_.address();
  ASSERT_TRUE(wc_->AddView("theirs", Cluster(Shape::kCylinder, 2)).ok());
  StartReplica();
  std::string error;
  EXPECT_GE(WaitFor(
                [&] {
                  auto i = rc_->GetInfo();
                  if (!i.ok() || !i->replica) return false;
                  error = i->replica->last_error;
                  return !error.empty();
                },
                kVisible),
            0)
      << replica_.log();
  EXPECT_NE(error.find("FAILED_PRECONDITION"), std::string::npos) << error;
  EXPECT_NE(error.find("start this replica with an empty --db"),
            std::string::npos)
      << error;
  EXPECT_EQ(ViewCounts(*rc_), (std::map<std::string, uint32_t>{{"mine", 1}}));
  auto info = rc_->GetInfo();
  ASSERT_TRUE(info.ok() && info->replica);
  EXPECT_FALSE(info->replica->connected);
  EXPECT_EQ(info->replica->applied_seq, 1u);  // its own add, nothing copied
}

// The stream itself, through a raw stub: heartbeat first, the log in seq
// order (an add whose view is gone is marked superseded), resuming after a
// seq, and the descriptor-settings check.
TEST_F(ReplicationTest, WatchViewsStreamsTheLogInOrder) {
  StartWriter();
  auto a = wc_->AddView("can", Cluster(Shape::kCylinder, 1));
  auto b = wc_->AddView("box", Cluster(Shape::kBox, 2));
  ASSERT_TRUE(a.ok() && b.ok());
  ASSERT_TRUE(wc_->DeleteView(a->view_id).ok());
  auto info = wc_->GetInfo();
  ASSERT_TRUE(info.ok());
  EXPECT_FALSE(info->replica.has_value());
  EXPECT_EQ(info->change_seq, 3u);

  auto stub = v1::Mugshot::NewStub(grpc::CreateChannel(
      writer_.address(), grpc::InsecureChannelCredentials()));
  auto read_n = [&](uint64_t after, size_t n) {
    grpc::ClientContext ctx;
    v1::WatchViewsRequest req;
    req.set_after_seq(after);
    req.set_descriptor_settings(info->descriptor_settings);
    auto reader = stub->WatchViews(&ctx, req);
    std::vector<v1::ViewChange> out(n);
    for (auto& m : out) {
      if (!reader->Read(&m)) break;
    }
    ctx.TryCancel();
    v1::ViewChange rest;
    while (reader->Read(&rest)) {
    }
    EXPECT_EQ(reader->Finish().error_code(), grpc::StatusCode::CANCELLED);
    return out;
  };
  std::vector<v1::ViewChange> all = read_n(0, 4);
  ASSERT_TRUE(all[0].has_heartbeat());
  EXPECT_EQ(all[0].heartbeat().latest_seq(), 3u);
  EXPECT_EQ(all[0].heartbeat().descriptor_settings(),
            info->descriptor_settings);
  EXPECT_EQ(all[0].heartbeat().database_id().size(), 32u);
  EXPECT_EQ(all[1].seq(), 1u);
  ASSERT_TRUE(all[1].has_added());
  EXPECT_EQ(all[1].added().view_id(), a->view_id);
  EXPECT_TRUE(all[1].added().superseded());  // deleted before it was sent
  EXPECT_EQ(all[2].seq(), 2u);
  ASSERT_TRUE(all[2].has_added());
  EXPECT_FALSE(all[2].added().superseded());
  EXPECT_EQ(all[2].added().view_id(), b->view_id);
  EXPECT_EQ(all[2].added().object(), "box");
  EXPECT_EQ(all[2].added().vfh_size(), 308);
  EXPECT_EQ(all[2].added().cluster_points(),
            SyntheticView(Shape::kBox, 2).size());
  EXPECT_FALSE(all[2].added().cluster().empty());
  EXPECT_EQ(all[3].seq(), 3u);
  ASSERT_TRUE(all[3].has_deleted());
  EXPECT_EQ(all[3].deleted().view_id(), a->view_id);

  std::vector<v1::ViewChange> tail = read_n(2, 2);
  EXPECT_TRUE(tail[0].has_heartbeat());
  EXPECT_EQ(tail[1].seq(), 3u);
  EXPECT_TRUE(tail[1].has_deleted());

  grpc::ClientContext ctx;
  v1::WatchViewsRequest req;
  req.set_descriptor_settings("{\"voxel_leaf_m\":0.01}");
  auto reader = stub->WatchViews(&ctx, req);
  v1::ViewChange m;
  EXPECT_FALSE(reader->Read(&m));
  grpc::Status st = reader->Finish();
  EXPECT_EQ(st.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_NE(st.error_message().find("descriptor settings differ"),
            std::string::npos)
      << st.error_message();
}

}  // namespace
}  // namespace mugshot::client
