// mugshot::client against a real mugshotd (spawned per test on an ephemeral
// port with a fresh database): every RPC, the bulk stream, dedup, restart
// persistence, health and deadlines. Kitchen-data cases skip without data.
#include <gtest/gtest.h>
#include <pcl/io/pcd_io.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <iostream>
#include <filesystem>
#include <limits>
#include <map>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "health_codec.h"
#include "mugshot/client/client.h"
#include "mugshot/client/pcl_adapter.h"
#include "client_views.h"
#include "mugshot/db/database.h"
#include "server_process.h"
#include "test_data.h"

namespace mugshot::client {
namespace {

namespace fs = std::filesystem;
using ::mugshot::testing::ServerProcess;
using ::mugshot::testing::Shape;
using ::mugshot::testing::SyntheticView;
using ::mugshot::testing::TempDir;

CloudInput Cluster(Shape shape, uint32_t seed) {
  return ::mugshot::testing::ClusterOf(shape, seed);
}

// The finite points of a kitchen PCD (x y z rgb + extra fields) as a cluster.
CloudInput LoadKitchenView(const fs::path& file) {
  pcl::PointCloud<pcl::PointXYZRGB> cloud;
  EXPECT_EQ(pcl::io::loadPCDFile(file.string(), cloud), 0) << file;
  StatusOr<CloudInput> in = CloudInputFromPcl(cloud);
  EXPECT_TRUE(in.ok()) << file << ": " << in.status();
  return in.ok() ? std::move(*in) : CloudInput{};
}

// Cluster files (not the *_vfh.pcd descriptors) of one kitchen object, sorted.
std::vector<fs::path> KitchenViews(const std::string& object) {
  std::vector<fs::path> out;
  const fs::path dir = ::mugshot::testing::DataPath("vfh-kitchen") / object;
  for (const auto& e : fs::directory_iterator(dir)) {
    const std::string name = e.path().filename().string();
    if (name.size() > 9 && name.substr(name.size() - 9) == "_nxyz.pcd") {
      out.push_back(e.path());
    }
  }
  std::sort(out.begin(), out.end());
  return out;
}

class ClientTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_FALSE(tmp_.path().empty());
    db_ = tmp_.path() / "t.db";
    ASSERT_TRUE(fs::exists(::mugshot::testing::MugshotdPath()))
        << ::mugshot::testing::MugshotdPath() << " not built";
    StartServer();
  }
  void TearDown() override {
    client_.reset();
    if (server_.running()) EXPECT_EQ(server_.Stop(), 0) << server_.log();
    // MUGSHOT_TEST_VERBOSE=1 shows the server log of every test.
    if (std::getenv("MUGSHOT_TEST_VERBOSE")) std::cerr << server_.log();
  }
  void StartServer() {
    ASSERT_TRUE(server_.Start(db_)) << server_.log();
    client_ = Client::Create(server_.address());
  }
  void RestartServer() {
    client_.reset();
    ASSERT_EQ(server_.Stop(), 0) << server_.log();
    StartServer();
  }
  std::map<std::string, uint32_t> ViewCounts() {
    return ::mugshot::testing::ViewCounts(*client_);
  }

  TempDir tmp_;
  fs::path db_;
  ServerProcess server_;
  std::unique_ptr<Client> client_;
};

TEST(HealthCodecTest, EncodesAndDecodesTheTwoMessages) {
  EXPECT_EQ(internal::EncodeHealthCheckRequest(""), "");
  EXPECT_EQ(internal::EncodeHealthCheckRequest("mugshot.v1.Mugshot"),
            std::string("\x0a\x12") + "mugshot.v1.Mugshot");
  EXPECT_EQ(internal::DecodeHealthCheckResponse(""), 0);  // all defaults
  EXPECT_EQ(internal::DecodeHealthCheckResponse("\x08\x01"), 1);
  EXPECT_EQ(internal::DecodeHealthCheckResponse("\x08\x02"), 2);
  // An unknown length-delimited field is skipped.
  EXPECT_EQ(internal::DecodeHealthCheckResponse(std::string("\x12\x01x\x08\x03", 5)), 3);
  EXPECT_EQ(internal::DecodeHealthCheckResponse("\x08"), std::nullopt);
  EXPECT_EQ(internal::DecodeHealthCheckResponse("\x12\x05x"), std::nullopt);
}

TEST_F(ClientTest, HealthIsServing) {
  StatusOr<HealthStatus> h = client_->CheckHealth();
  ASSERT_TRUE(h.ok()) << h.status();
  EXPECT_EQ(*h, HealthStatus::kServing);
}

TEST_F(ClientTest, InfoOnEmptyDatabase) {
  StatusOr<Info> info = client_->GetInfo();
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_EQ(info->object_count, 0u);
  EXPECT_EQ(info->view_count, 0u);
  EXPECT_FALSE(info->version.empty());
  EXPECT_NE(std::find(info->metrics.begin(), info->metrics.end(), "chi2"),
            info->metrics.end());
}

TEST_F(ClientTest, AddViewListAndDelete) {
  StatusOr<AddViewResult> a = client_->AddView("can", Cluster(Shape::kCylinder, 1));
  StatusOr<AddViewResult> b = client_->AddView("can", Cluster(Shape::kCylinder, 2));
  StatusOr<AddViewResult> c =
      client_->AddView("box", Cluster(Shape::kBox, 3), {{"file", "box3.pcd"}});
  ASSERT_TRUE(a.ok()) << a.status() << server_.log();
  ASSERT_TRUE(b.ok()) << b.status();
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_TRUE(a->created);
  EXPECT_TRUE(b->created);
  EXPECT_TRUE(c->created);
  EXPECT_EQ(std::set<int64_t>({a->view_id, b->view_id, c->view_id}).size(), 3u);
  // The can stands along camera -y (the "up" used without a plane) and is
  // 12 cm tall.
  EXPECT_FALSE(a->geometry.plane_known);
  EXPECT_NEAR(a->geometry.height_m, 0.12, 0.005);

  EXPECT_EQ(ViewCounts(), (std::map<std::string, uint32_t>{{"box", 1}, {"can", 2}}));
  StatusOr<Info> info = client_->GetInfo();
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_EQ(info->object_count, 2u);
  EXPECT_EQ(info->view_count, 3u);

  StatusOr<uint32_t> deleted = client_->DeleteObject("can");
  ASSERT_TRUE(deleted.ok()) << deleted.status();
  EXPECT_EQ(*deleted, 2u);
  EXPECT_EQ(ViewCounts(), (std::map<std::string, uint32_t>{{"box", 1}}));
  EXPECT_EQ(client_->DeleteObject("can").status().code(), StatusCode::kNotFound);

  EXPECT_TRUE(client_->DeleteView(c->view_id).ok());
  EXPECT_EQ(client_->DeleteView(c->view_id).code(), StatusCode::kNotFound);
  EXPECT_TRUE(ViewCounts().empty());
}

TEST_F(ClientTest, DuplicateUploadIsStoredOnce) {
  const CloudInput view = Cluster(Shape::kSphere, 7);
  StatusOr<AddViewResult> first = client_->AddView("ball", view);
  ASSERT_TRUE(first.ok()) << first.status();
  EXPECT_TRUE(first->created);
  StatusOr<AddViewResult> second = client_->AddView("ball", view);
  ASSERT_TRUE(second.ok()) << second.status();
  EXPECT_FALSE(second->created);
  EXPECT_EQ(second->view_id, first->view_id);
  EXPECT_EQ(ViewCounts(), (std::map<std::string, uint32_t>{{"ball", 1}}));
}

TEST_F(ClientTest, LocalInputErrorsNeedNoServer) {
  CloudInput empty;
  empty.data = ClusterInput{};
  EXPECT_EQ(client_->AddView("x", empty).status().code(),
            StatusCode::kInvalidArgument);
  CloudInput frame;
  RgbdInput f;
  f.depth.width = 4;
  f.depth.height = 4;
  f.depth.data.resize(15);  // not width * height
  frame.data = f;
  EXPECT_EQ(client_->Classify(frame).status().code(),
            StatusCode::kInvalidArgument);
  // Encoding is where that error comes from; an empty EncodedCloud is
  // refused before anything is sent.
  EXPECT_EQ(Client::Encode(frame).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(client_->Classify(EncodedCloud()).status().code(),
            StatusCode::kInvalidArgument);
}

TEST_F(ClientTest, BulkUploadDedupAndRestartFindsEveryView) {
  std::vector<ViewUpload> views;
  for (uint32_t seed = 10; seed < 14; ++seed) {
    for (Shape s : {Shape::kCylinder, Shape::kBox, Shape::kSphere}) {
      views.push_back({::mugshot::testing::ShapeName(s), Cluster(s, seed),
                       {{"seed", std::to_string(seed)}}});
    }
  }
  std::vector<BulkProgress> progress;
  StatusOr<BulkResult> bulk = client_->AddViews(
      views, [&](const BulkProgress& p) { progress.push_back(p); });
  ASSERT_TRUE(bulk.ok()) << bulk.status() << server_.log();
  EXPECT_EQ(bulk->received, views.size());
  EXPECT_EQ(bulk->created, views.size());
  EXPECT_EQ(bulk->duplicates, 0u);
  EXPECT_EQ(bulk->failed, 0u);
  EXPECT_TRUE(bulk->errors.empty());
  ASSERT_EQ(bulk->view_ids.size(), views.size());
  EXPECT_EQ(std::set<int64_t>(bulk->view_ids.begin(), bulk->view_ids.end()).size(),
            views.size());
  EXPECT_EQ(std::count(bulk->view_ids.begin(), bulk->view_ids.end(), 0), 0);
  ASSERT_EQ(progress.size(), views.size());
  for (size_t i = 0; i < progress.size(); ++i) {
    EXPECT_EQ(progress[i].sent, i + 1);
    EXPECT_EQ(progress[i].total, views.size());
    if (i > 0) EXPECT_GT(progress[i].bytes_sent, progress[i - 1].bytes_sent);
  }
  const std::map<std::string, uint32_t> expected = {
      {"ball", 4}, {"box", 4}, {"can", 4}};
  EXPECT_EQ(ViewCounts(), expected);

  // The same upload again stores nothing new and returns the same ids.
  StatusOr<BulkResult> again = client_->AddViews(views);
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_EQ(again->created, 0u);
  EXPECT_EQ(again->duplicates, views.size());
  EXPECT_EQ(again->view_ids, bulk->view_ids);
  EXPECT_EQ(ViewCounts(), expected);

  RestartServer();
  EXPECT_EQ(ViewCounts(), expected);
  for (size_t i = 0; i < views.size(); ++i) {
    StatusOr<AddViewResult> r = client_->AddView(views[i].object, views[i].cloud);
    ASSERT_TRUE(r.ok()) << r.status();
    EXPECT_FALSE(r->created) << "view " << i << " lost by the restart";
    EXPECT_EQ(r->view_id, bulk->view_ids[i]);
  }
  StatusOr<Info> info = client_->GetInfo();
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_EQ(info->view_count, views.size());
}

// mugshotd stores what it prepared for classification (the calibration,
// and the index's lists above 4096 views) when it shuts down after the views
// changed, and a restart on unchanged views reads it back instead of
// recomputing: the answers stay exactly the same. A snapshot that cannot be
// read is ignored (recomputed, then replaced), never fatal.
TEST_F(ClientTest, RestartReadsBackWhatWasPreparedAndAnswersTheSame) {
  std::vector<ViewUpload> views;
  for (uint32_t seed = 30; seed < 34; ++seed) {
    for (Shape s : {Shape::kCylinder, Shape::kBox, Shape::kSphere}) {
      views.push_back({::mugshot::testing::ShapeName(s), Cluster(s, seed), {}});
    }
  }
  ASSERT_TRUE(client_->AddViews(views).ok());
  std::vector<CloudInput> queries;
  for (Shape s : {Shape::kCylinder, Shape::kBox, Shape::kSphere}) {
    queries.push_back(Cluster(s, 90));
  }
  auto answers = [&]() {
    std::vector<ObjectResult> out;
    for (const CloudInput& q : queries) {
      StatusOr<ClassifyResult> r = client_->Classify(q);
      EXPECT_TRUE(r.ok()) << r.status();
      if (r.ok() && !r->objects.empty()) out.push_back(r->objects.front());
    }
    return out;
  };
  auto expect_same = [](const std::vector<ObjectResult>& got,
                        const std::vector<ObjectResult>& want) {
    ASSERT_EQ(got.size(), want.size());
    for (std::size_t i = 0; i < want.size(); ++i) {
      EXPECT_EQ(got[i].label, want[i].label) << i;
      EXPECT_EQ(got[i].confidence, want[i].confidence) << i;
      ASSERT_EQ(got[i].candidates.size(), want[i].candidates.size()) << i;
      for (std::size_t c = 0; c < want[i].candidates.size(); ++c) {
        EXPECT_EQ(got[i].candidates[c].view_id, want[i].candidates[c].view_id);
        EXPECT_EQ(got[i].candidates[c].score, want[i].candidates[c].score);
      }
    }
  };
  const std::vector<ObjectResult> before = answers();
  ASSERT_EQ(before.size(), queries.size());
  EXPECT_EQ(before[0].label, "can");

  // The server log is appended to across restarts: each start is read
  // from where the previous one ended.
  std::size_t seen = server_.log().size();
  auto log_since = [&]() { return server_.log().substr(seen); };
  client_.reset();
  ASSERT_EQ(server_.Stop(), 0) << server_.log();
  std::string log = log_since();
  // The views changed since the start (there were none): saved at shutdown.
  EXPECT_NE(log.find("prepared-models snapshot saved"), std::string::npos)
      << log;
  seen = server_.log().size();
  StartServer();
  log = log_since();
  EXPECT_NE(log.find("prepared-models snapshot restored"), std::string::npos)
      << log;
  expect_same(answers(), before);

  client_.reset();
  ASSERT_EQ(server_.Stop(), 0) << server_.log();
  {
    auto db = db::Database::Open(db_.string());
    ASSERT_TRUE(db.ok()) << db.status();
    auto entry = (*db)->GetDerived("prepared_models");
    ASSERT_TRUE(entry.ok() && entry->has_value());
    EXPECT_EQ((*entry)->key.rfind("views=12 ", 0), 0u) << (*entry)->key;
    ASSERT_TRUE(
        (*db)
            ->PutDerived("prepared_models", (*entry)->key, "not a snapshot")
            .ok());
  }
  seen = server_.log().size();
  StartServer();
  log = log_since();
  EXPECT_NE(log.find("prepared-models snapshot not used: DATA_LOSS"),
            std::string::npos)
      << log;
  EXPECT_NE(log.find("prepared-models snapshot saved"), std::string::npos)
      << log;
  expect_same(answers(), before);
}

TEST_F(ClientTest, BulkUploadReportsABadViewAndKeepsGoing) {
  std::vector<ViewUpload> views = {
      {"can", Cluster(Shape::kCylinder, 20), {}},
      {"", Cluster(Shape::kCylinder, 21), {}},  // invalid object name
      {"box", Cluster(Shape::kBox, 22), {}},
  };
  StatusOr<BulkResult> bulk = client_->AddViews(views);
  ASSERT_TRUE(bulk.ok()) << bulk.status();
  EXPECT_EQ(bulk->received, 3u);
  EXPECT_EQ(bulk->created, 2u);
  EXPECT_EQ(bulk->failed, 1u);
  ASSERT_EQ(bulk->view_ids.size(), 3u);
  EXPECT_NE(bulk->view_ids[0], 0);
  EXPECT_EQ(bulk->view_ids[1], 0);
  EXPECT_NE(bulk->view_ids[2], 0);
  ASSERT_EQ(bulk->errors.size(), 1u);
  EXPECT_EQ(bulk->errors[0].rfind("view 1:", 0), 0u) << bulk->errors[0];
  EXPECT_EQ(ViewCounts(), (std::map<std::string, uint32_t>{{"box", 1}, {"can", 1}}));
}

// One stream of 100 views, more than one group-commit batch (64), with 10
// views sent a second time: in the same batch as their first copy, in a
// later one, and right after themselves.
TEST_F(ClientTest, BulkUploadOfAHundredViewsInOneStream) {
  std::vector<ViewUpload> unique;
  for (uint32_t seed = 100; seed < 130; ++seed) {
    for (Shape s : {Shape::kCylinder, Shape::kBox, Shape::kSphere}) {
      unique.push_back(
          {::mugshot::testing::ShapeName(s), Cluster(s, seed), {}});
    }
  }
  ASSERT_EQ(unique.size(), 90u);
  // (after unique view a, send unique view b again)
  const std::vector<std::pair<size_t, size_t>> repeats = {
      {5, 0},   {10, 3},  {40, 1},  {64, 64}, {70, 2},
      {75, 30}, {85, 80}, {86, 86}, {88, 10}, {89, 89}};
  std::vector<ViewUpload> stream;
  std::vector<size_t> which;  // stream position -> unique view
  std::vector<bool> first;    // first time this unique view is sent
  for (size_t u = 0; u < unique.size(); ++u) {
    stream.push_back(unique[u]);
    which.push_back(u);
    first.push_back(true);
    for (const auto& [after, again] : repeats) {
      if (after != u) continue;
      stream.push_back(unique[again]);
      which.push_back(again);
      first.push_back(false);
    }
  }
  ASSERT_EQ(stream.size(), 100u);

  StatusOr<BulkResult> bulk = client_->AddViews(stream);
  ASSERT_TRUE(bulk.ok()) << bulk.status() << server_.log();
  EXPECT_EQ(bulk->received, 100u);
  EXPECT_EQ(bulk->created, 90u);
  EXPECT_EQ(bulk->duplicates, 10u);
  EXPECT_EQ(bulk->failed, 0u);
  EXPECT_TRUE(bulk->errors.empty()) << bulk->errors.front();
  ASSERT_EQ(bulk->view_ids.size(), 100u);
  std::vector<int64_t> id_of(unique.size(), 0);
  int64_t last_new = 0;
  for (size_t i = 0; i < stream.size(); ++i) {
    const int64_t id = bulk->view_ids[i];
    ASSERT_NE(id, 0) << "position " << i;
    if (first[i]) {
      // New views get ascending ids in stream order.
      EXPECT_GT(id, last_new) << "position " << i;
      last_new = id;
      id_of[which[i]] = id;
    } else {
      EXPECT_EQ(id, id_of[which[i]]) << "repeat at position " << i;
    }
  }
  EXPECT_EQ(
      std::set<int64_t>(bulk->view_ids.begin(), bulk->view_ids.end()).size(),
      90u);

  const std::map<std::string, uint32_t> expected = {
      {"ball", 30}, {"box", 30}, {"can", 30}};
  EXPECT_EQ(ViewCounts(), expected);
  StatusOr<Info> info = client_->GetInfo();
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_EQ(info->view_count, 90u);
  EXPECT_EQ(info->object_count, 3u);
  // The store agrees view by view: a unary repeat finds the stream's id.
  for (size_t u : {0u, 45u, 89u}) {
    StatusOr<AddViewResult> r =
        client_->AddView(unique[u].object, unique[u].cloud);
    ASSERT_TRUE(r.ok()) << r.status();
    EXPECT_FALSE(r->created) << u;
    EXPECT_EQ(r->view_id, id_of[u]) << u;
  }
  // And the index learnt them: a stored view classifies as its object.
  StatusOr<ClassifyResult> c = client_->Classify(unique[46].cloud);
  ASSERT_TRUE(c.ok()) << c.status();
  ASSERT_EQ(c->objects.size(), 1u);
  EXPECT_EQ(c->objects[0].best_label, unique[46].object);
}

// A stream that pauses does not keep its views back until it ends: the
// batch of what was sent so far is committed (the batch age limit) and
// another client sees it while the stream is still open.
TEST_F(ClientTest, BulkUploadCommitsWhatWasSentWhileTheStreamPauses) {
  std::unique_ptr<Client> watcher = Client::Create(server_.address());
  uint32_t sent = 0;
  bool seen = false;
  auto next = [&](ViewUpload* out) {
    if (sent == 3) {
      // Generous bound, only so that a regression fails instead of hanging.
      for (int i = 0; i < 400 && !seen; ++i) {
        StatusOr<Info> info = watcher->GetInfo();
        seen = info.ok() && info->view_count == 3;
        if (!seen) std::this_thread::sleep_for(std::chrono::milliseconds(50));
      }
    }
    if (sent == 5) return false;
    const Shape s = sent % 2 == 0 ? Shape::kBox : Shape::kSphere;
    *out = {::mugshot::testing::ShapeName(s), Cluster(s, 200 + sent), {}};
    ++sent;
    return true;
  };
  StatusOr<BulkResult> bulk = client_->AddViews(next);
  ASSERT_TRUE(bulk.ok()) << bulk.status();
  EXPECT_TRUE(seen) << "the first 3 views were not committed during the pause";
  EXPECT_EQ(bulk->created, 5u);
  EXPECT_EQ(ViewCounts(),
            (std::map<std::string, uint32_t>{{"ball", 2}, {"box", 3}}));
}

TEST_F(ClientTest, ClassifiesAHeldOutSyntheticView) {
  std::vector<ViewUpload> views;
  for (uint32_t seed = 30; seed < 33; ++seed) {
    for (Shape s : {Shape::kCylinder, Shape::kBox, Shape::kSphere}) {
      views.push_back({::mugshot::testing::ShapeName(s), Cluster(s, seed), {}});
    }
  }
  StatusOr<BulkResult> bulk = client_->AddViews(views);
  ASSERT_TRUE(bulk.ok()) << bulk.status();
  ASSERT_EQ(bulk->created, views.size());
  for (Shape s : {Shape::kCylinder, Shape::kBox, Shape::kSphere}) {
    const CloudInput probe = Cluster(s, 99);
    StatusOr<ClassifyResult> r = client_->Classify(probe);
    ASSERT_TRUE(r.ok()) << r.status();
    ASSERT_EQ(r->objects.size(), 1u);
    const ObjectResult& o = r->objects[0];
    EXPECT_EQ(o.best_label, ::mugshot::testing::ShapeName(s));
    EXPECT_GT(o.points, 0u);
    EXPECT_FALSE(o.candidates.empty());
    std::printf("[figure] synthetic %s -> label %s (best %s, confidence %.2f)\n",
                ::mugshot::testing::ShapeName(s), o.label.c_str(),
                o.best_label.c_str(), o.confidence);
  }
}

// ClassifyOptions::min_confidence: a label less sure than the minimum comes
// back unknown, with the best label kept and the reason given; a minimum
// outside [0, 1] is refused and the server goes on serving.
TEST_F(ClientTest, MinConfidenceTurnsUnsureLabelsIntoUnknown) {
  // Two names for views of one shape: a new view of it is either, and
  // the confidence says so.
  std::vector<ViewUpload> views;
  for (uint32_t seed = 30; seed < 36; ++seed) {
    views.push_back({seed < 33 ? "box_a" : "box_b", Cluster(Shape::kBox, seed), {}});
    views.push_back({"sphere", Cluster(Shape::kSphere, seed), {}});
  }
  StatusOr<BulkResult> bulk = client_->AddViews(views);
  ASSERT_TRUE(bulk.ok()) << bulk.status();
  const CloudInput probe = Cluster(Shape::kBox, 99);
  StatusOr<ClassifyResult> plain = client_->Classify(probe);
  ASSERT_TRUE(plain.ok()) << plain.status();
  ASSERT_EQ(plain->objects.size(), 1u);
  const ObjectResult o = plain->objects[0];
  const std::string name = o.label;
  ASSERT_TRUE(name == "box_a" || name == "box_b") << name << ": " << o.unknown_reason;
  ASSERT_GT(o.confidence, 0.0f);
  ASSERT_LT(o.confidence, 0.999f);

  ClassifyOptions opts;
  opts.min_confidence = o.confidence / 2;
  StatusOr<ClassifyResult> lax = client_->Classify(probe, opts);
  ASSERT_TRUE(lax.ok()) << lax.status();
  EXPECT_EQ(lax->objects.at(0).label, name);
  EXPECT_FLOAT_EQ(lax->objects.at(0).confidence, o.confidence);

  opts.min_confidence = std::min(1.0f, o.confidence + 1e-3f);
  StatusOr<ClassifyResult> strict = client_->Classify(probe, opts);
  ASSERT_TRUE(strict.ok()) << strict.status();
  const ObjectResult& u = strict->objects.at(0);
  EXPECT_EQ(u.label, "unknown");
  EXPECT_EQ(u.best_label, name);
  EXPECT_NE(u.unknown_reason.find("confidence"), std::string::npos)
      << u.unknown_reason;
  EXPECT_NE(u.unknown_reason.find("minimum"), std::string::npos)
      << u.unknown_reason;
  // With rejection off the minimum does not apply.
  opts.disable_unknown = true;
  StatusOr<ClassifyResult> off = client_->Classify(probe, opts);
  ASSERT_TRUE(off.ok()) << off.status();
  EXPECT_EQ(off->objects.at(0).label, name);

  for (float bad : {1.5f, -0.1f, std::numeric_limits<float>::quiet_NaN()}) {
    ClassifyOptions b;
    b.min_confidence = bad;
    StatusOr<ClassifyResult> r = client_->Classify(probe, b);
    ASSERT_FALSE(r.ok()) << bad;
    EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument) << bad;
    EXPECT_NE(r.status().message().find("min_confidence"), std::string::npos)
        << r.status().message();
  }
  StatusOr<ClassifyResult> again = client_->Classify(probe);
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_EQ(again->objects.at(0).label, name);
}

// Three kitchen objects of clearly different shape (chosen from objects.csv
// before running anything): train on every view but the first, classify
// the first.
TEST_F(ClientTest, ClassifiesHeldOutKitchenViews) {
  MUGSHOT_REQUIRE_DATA("vfh-kitchen");
  const std::vector<std::string> objects = {"001.324.25", "100.922.16",
                                            "401.431.44"};
  std::vector<ViewUpload> train;
  std::map<std::string, fs::path> held_out;
  for (const std::string& obj : objects) {
    std::vector<fs::path> files = KitchenViews(obj);
    ASSERT_GE(files.size(), 3u) << obj;
    held_out[obj] = files[0];
    for (size_t i = 1; i < files.size(); ++i) {
      train.push_back({obj, LoadKitchenView(files[i]),
                       {{"file", files[i].filename().string()}}});
    }
  }
  StatusOr<BulkResult> bulk = client_->AddViews(train);
  ASSERT_TRUE(bulk.ok()) << bulk.status();
  ASSERT_EQ(bulk->created, train.size()) << ::testing::PrintToString(bulk->errors);

  ClassifyOptions opts;
  opts.metric = Metric::kChi2;
  int correct = 0;
  for (const auto& [obj, file] : held_out) {
    StatusOr<ClassifyResult> r = client_->Classify(LoadKitchenView(file), opts);
    ASSERT_TRUE(r.ok()) << file << ": " << r.status();
    ASSERT_FALSE(r->objects.empty()) << file;
    const ObjectResult& o = r->objects[0];
    std::printf("[figure] kitchen held-out %s -> %s (best %s, conf %.2f)\n",
                obj.c_str(), o.label.c_str(), o.best_label.c_str(),
                o.confidence);
    EXPECT_EQ(o.label, obj) << file << " (best " << o.best_label << ", "
                            << o.unknown_reason << ")";
    correct += o.label == obj;
  }
  std::printf("[figure] client kitchen held-out accuracy: %d/%zu\n", correct,
              held_out.size());
}

// An organized Kinect frame goes through the adapter as an RGB-D frame; the
// intrinsics fitted from its points match the sensor's (fx = fy = 525,
// cx = 320, cy = 240 per the data README), and the server segments it.
TEST_F(ClientTest, OrganizedPcdTravelsAsRgbdFrame) {
  MUGSHOT_REQUIRE_DATA("pcl-scenes/grabber_sequences");
  const fs::path dir =
      ::mugshot::testing::DataPath("pcl-scenes/grabber_sequences/pcd");
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(dir)) files.push_back(e.path());
  std::sort(files.begin(), files.end());
  ASSERT_FALSE(files.empty());
  pcl::PointCloud<pcl::PointXYZRGB> cloud;
  ASSERT_EQ(pcl::io::loadPCDFile(files[0].string(), cloud), 0);
  ASSERT_TRUE(cloud.isOrganized());
  StatusOr<CloudInput> in = CloudInputFromPcl(cloud);
  ASSERT_TRUE(in.ok()) << in.status();
  const RgbdInput* frame = std::get_if<RgbdInput>(&in->data);
  ASSERT_NE(frame, nullptr);
  EXPECT_EQ(frame->depth.width, 640u);
  EXPECT_EQ(frame->depth.height, 480u);
  EXPECT_NEAR(frame->intrinsics.fx, 525.0f, 5.0f);
  EXPECT_NEAR(frame->intrinsics.fy, 525.0f, 5.0f);
  EXPECT_NEAR(frame->intrinsics.cx, 320.0f, 5.0f);
  EXPECT_NEAR(frame->intrinsics.cy, 240.0f, 5.0f);

  // Classify needs at least one model.
  ASSERT_TRUE(client_->AddView("can", Cluster(Shape::kCylinder, 50)).ok());
  StatusOr<ClassifyResult> r = client_->Classify(*in);
  ASSERT_TRUE(r.ok()) << r.status();
  // A laptop and a box on the floor: the floor is the plane, and at least
  // one object stands on it.
  EXPECT_TRUE(r->plane.has_value());
  EXPECT_FALSE(r->objects.empty());
  for (size_t i = 1; i < r->objects.size(); ++i) {
    EXPECT_GE(r->objects[i - 1].points, r->objects[i].points);
  }

  // The same frame encoded once and sent twice gets the same answer.
  StatusOr<EncodedCloud> encoded = Client::Encode(*in);
  ASSERT_TRUE(encoded.ok()) << encoded.status();
  EXPECT_GT(encoded->bytes(), 10'000u);  // RVL + JPEG of a VGA frame
  // The design's budget for a VGA frame on the wire (docs/PERFORMANCE.md),
  // against 9.2 MB raw.
  EXPECT_LE(encoded->bytes(), 150'000u);
  for (int i = 0; i < 2; ++i) {
    StatusOr<ClassifyResult> again = client_->Classify(*encoded);
    ASSERT_TRUE(again.ok()) << again.status();
    ASSERT_EQ(again->objects.size(), r->objects.size());
    for (size_t k = 0; k < r->objects.size(); ++k) {
      EXPECT_EQ(again->objects[k].label, r->objects[k].label);
      EXPECT_EQ(again->objects[k].points, r->objects[k].points);
    }
    EXPECT_EQ(again->plane, r->plane);
  }
}

TEST_F(ClientTest, DeadlineIsHonoured) {
  ASSERT_TRUE(client_->AddView("can", Cluster(Shape::kCylinder, 40)).ok());
  // A deadline that has passed when the call starts: DEADLINE_EXCEEDED
  // however fast the server is. (1 ms was racy: Classify of one small
  // cluster on a warm channel came back in under 1 ms.) If the client did
  // not set the deadline on the call, the call would succeed.
  CallOptions tiny;
  tiny.timeout = std::chrono::milliseconds(0);
  auto fresh = Client::Create(server_.address());
  StatusOr<ClassifyResult> r =
      fresh->Classify(Cluster(Shape::kCylinder, 41), {}, tiny);
  EXPECT_EQ(r.status().code(), StatusCode::kDeadlineExceeded) << r.status();
  // The client-wide default applies too.
  ClientOptions opts;
  opts.timeout = std::chrono::milliseconds(0);
  auto hasty = Client::Create(server_.address(), opts);
  EXPECT_EQ(hasty->Classify(Cluster(Shape::kCylinder, 42)).status().code(),
            StatusCode::kDeadlineExceeded);
  // ... and a sane deadline still works afterwards.
  StatusOr<ClassifyResult> ok = fresh->Classify(Cluster(Shape::kCylinder, 41));
  EXPECT_TRUE(ok.ok()) << ok.status();
}

TEST_F(ClientTest, ServerDownIsUnavailable) {
  const std::string address = server_.address();
  ASSERT_EQ(server_.Stop(), 0) << server_.log();
  auto client = Client::Create(address);
  EXPECT_EQ(client->ListObjects().status().code(), StatusCode::kUnavailable);
  EXPECT_EQ(client->CheckHealth().status().code(), StatusCode::kUnavailable);
}

}  // namespace
}  // namespace mugshot::client
