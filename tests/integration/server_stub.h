// A real mugshotd under test with raw gRPC stubs: start it on a fresh
// database in a temporary folder, send requests, snapshot what it stores.
// For the tests that speak the wire protocol directly (hostile and
// malformed requests). Not thread-safe; one Server per test or suite.
#pragma once

#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <stdlib.h>

#include <chrono>
#include <filesystem>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "health.grpc.pb.h"
#include "mugshot/v1/mugshot.grpc.pb.h"
#include "mugshot/wire/codec.h"
#include "server_process.h"
#include "synthetic.h"

namespace mugshot::testing {

inline std::string MakeTempDir() {
  std::string tmpl = (std::filesystem::temp_directory_path() / "mugshotd-test-XXXXXX").string();
  if (mkdtemp(tmpl.data()) == nullptr) return "";
  return tmpl;
}

inline std::unique_ptr<grpc::ClientContext> Ctx() {
  auto ctx = std::make_unique<grpc::ClientContext>();
  ctx->set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
  return ctx;
}

inline v1::Cloud ClusterCloud(const wire::Points& pts, float quantum = 0.001f,
                       bool with_plane = true) {
  v1::Cloud c;
  auto* pc = c.mutable_cluster();
  auto blob = wire::EncodeCluster(pts, quantum);
  EXPECT_TRUE(blob.ok()) << blob.status();
  pc->set_point_count(static_cast<uint32_t>(pts.size()));
  pc->set_quantum_m(quantum);
  pc->set_data(blob.ok() ? *blob : "");
  if (with_plane) {
    const Eigen::Vector4f p = ScenePlane();
    for (int i = 0; i < 4; ++i) pc->add_plane(p[i]);
  }
  return c;
}

inline v1::Cloud FrameCloud(const SyntheticFrame& f) {
  v1::Cloud c;
  auto* fr = c.mutable_frame();
  fr->set_width(f.depth.width);
  fr->set_height(f.depth.height);
  fr->set_fx(f.intrinsics.fx);
  fr->set_fy(f.intrinsics.fy);
  fr->set_cx(f.intrinsics.cx);
  fr->set_cy(f.intrinsics.cy);
  fr->set_depth_unit_m(f.depth_unit_m);
  fr->set_depth_encoding(v1::DEPTH_ENCODING_ZSTD);
  auto depth = wire::EncodeDepth(f.depth, wire::DepthCodec::kZstd);
  EXPECT_TRUE(depth.ok()) << depth.status();
  fr->set_depth(depth.ok() ? *depth : "");
  fr->set_color_encoding(v1::COLOR_ENCODING_NONE);
  return c;
}

struct Snapshot {
  std::vector<std::pair<std::string, uint32_t>> objects;
  uint64_t views = 0;
  bool operator==(const Snapshot& o) const {
    return objects == o.objects && views == o.views;
  }
};

// One running server with its stubs.
struct Server {
  std::string dir;
  ServerProcess process;
  std::unique_ptr<v1::Mugshot::Stub> stub;
  std::unique_ptr<grpc::health::v1::Health::Stub> health;

  bool Start(const std::vector<std::string>& extra, std::string* error) {
    dir = MakeTempDir();
    if (dir.empty()) {
      *error = "mkdtemp failed";
      return false;
    }
    if (!process.Start(dir + "/t.db", extra)) {
      *error = process.log();
      return false;
    }
    auto channel = grpc::CreateChannel(process.address(),
                                       grpc::InsecureChannelCredentials());
    stub = v1::Mugshot::NewStub(channel);
    health = grpc::health::v1::Health::NewStub(channel);
    return true;
  }
  ~Server() {
    if (!dir.empty()) {
      std::error_code ec;
      std::filesystem::remove_all(dir, ec);
    }
  }

  // Drops the channel first: an idle open connection makes the server's
  // graceful shutdown wait out part of its grace period.
  int Stop() {
    stub.reset();
    health.reset();
    return process.Stop();
  }

  bool Healthy() {
    grpc::health::v1::HealthCheckRequest req;
    grpc::health::v1::HealthCheckResponse resp;
    auto ctx = Ctx();
    return health->Check(ctx.get(), req, &resp).ok() &&
           resp.status() == grpc::health::v1::HealthCheckResponse::SERVING;
  }

  Snapshot Take() {
    Snapshot s;
    v1::ListObjectsResponse list;
    auto ctx = Ctx();
    EXPECT_TRUE(stub->ListObjects(ctx.get(), {}, &list).ok());
    for (const auto& o : list.objects()) {
      s.objects.emplace_back(o.name(), o.view_count());
    }
    v1::GetInfoResponse info;
    auto ctx2 = Ctx();
    EXPECT_TRUE(stub->GetInfo(ctx2.get(), {}, &info).ok());
    s.views = info.view_count();
    return s;
  }

  grpc::Status AddView(const std::string& object, const v1::Cloud& cloud,
                       v1::AddViewResponse* resp) {
    v1::AddViewRequest req;
    req.set_object(object);
    *req.mutable_cloud() = cloud;
    auto ctx = Ctx();
    return stub->AddView(ctx.get(), req, resp);
  }

  grpc::Status Classify(const v1::ClassifyRequest& req,
                        v1::ClassifyResponse* resp) {
    auto ctx = Ctx();
    return stub->Classify(ctx.get(), req, resp);
  }
};

// A gtest fixture whose whole suite shares one real mugshotd (--workers 2),
// seeded with Suite::Seeds() (object name, cloud) and snapshotted, so that
// each test can check that a rejected request changed nothing. Derive as
// `class MyTest : public SeededServerTest<MyTest>` and give MyTest a
// static Seeds().
template <typename Suite>
class SeededServerTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    server_ = new Server;
    std::string error;
    if (!server_->Start({"--workers", "2"}, &error)) {
      setup_error_ = new std::string(error);
      return;
    }
    v1::AddViewResponse r;
    for (const auto& [name, cloud] : Suite::Seeds()) {
      grpc::Status s = server_->AddView(name, cloud, &r);
      if (!s.ok() || !r.created()) {
        setup_error_ = new std::string("seeding " + name +
                                       " failed: " + s.error_message());
        return;
      }
    }
    baseline_ = new Snapshot(server_->Take());
  }

  static void TearDownTestSuite() {
    if (server_ != nullptr && server_->process.port() > 0) {
      EXPECT_EQ(server_->Stop(), 0) << "mugshotd did not exit cleanly";
    }
    delete server_;
    delete baseline_;
    delete setup_error_;
    server_ = nullptr;
    baseline_ = nullptr;
    setup_error_ = nullptr;
  }

  void SetUp() override {
    if (setup_error_ != nullptr) FAIL() << *setup_error_;
  }

  // The exact code, a message naming the problem, a live server, and an
  // unchanged database.
  void ExpectRejected(const grpc::Status& s, grpc::StatusCode code,
                      const std::string& needle) {
    EXPECT_EQ(s.error_code(), code) << s.error_message();
    EXPECT_FALSE(s.error_message().empty());
    EXPECT_NE(s.error_message().find(needle), std::string::npos)
        << "message '" << s.error_message() << "' does not mention '"
        << needle << "'";
    EXPECT_TRUE(server_->Healthy());
    EXPECT_TRUE(server_->Take() == *baseline_) << "the database changed";
  }

  static inline Server* server_ = nullptr;
  static inline Snapshot* baseline_ = nullptr;
  static inline std::string* setup_error_ = nullptr;
};

}  // namespace mugshot::testing
