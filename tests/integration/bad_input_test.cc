// Malformed and hostile requests against the real mugshotd binary. Each
// must get the exact status code with a message naming the problem, and
// must leave the server healthy and the model database unchanged.
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <stdlib.h>
#include <zstd.h>

#include <chrono>
#include <filesystem>
#include <memory>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "health.grpc.pb.h"
#include "mugshot/core/descriptors.h"
#include "mugshot/db/database.h"
#include "mugshot/v1/mugshot.grpc.pb.h"
#include "mugshot/wire/codec.h"
#include "server_process.h"
#include "server_stub.h"
#include "synthetic.h"

namespace mugshot {
namespace {

namespace fs = std::filesystem;
using grpc::StatusCode;
using testing::MakeBoxCluster;
using testing::MakeSceneFrame;
using testing::Rgb;
using testing::ClusterCloud;
using testing::Ctx;
using testing::FrameCloud;
using testing::MakeTempDir;
using testing::Server;
using testing::ServerProcess;
using testing::Snapshot;

// A valid zstd stream that inflates to `bytes` zero bytes (a few KB on the
// wire): the decompression bomb.
std::string ZstdBomb(std::size_t bytes) {
  ZSTD_CCtx* cctx = ZSTD_createCCtx();
  std::vector<char> zeros(1 << 20, 0);
  std::string out;
  std::vector<char> buf(ZSTD_CStreamOutSize());
  for (std::size_t done = 0; done < bytes; done += zeros.size()) {
    ZSTD_inBuffer in{zeros.data(), zeros.size(), 0};
    while (in.pos < in.size) {
      ZSTD_outBuffer o{buf.data(), buf.size(), 0};
      ZSTD_compressStream2(cctx, &o, &in, ZSTD_e_continue);
      out.append(buf.data(), o.pos);
    }
  }
  for (;;) {
    ZSTD_inBuffer in{nullptr, 0, 0};
    ZSTD_outBuffer o{buf.data(), buf.size(), 0};
    const std::size_t left = ZSTD_compressStream2(cctx, &o, &in, ZSTD_e_end);
    out.append(buf.data(), o.pos);
    if (left == 0) break;
  }
  ZSTD_freeCCtx(cctx);
  return out;
}

wire::Points BoxA() { return MakeBoxCluster(0.12f, 0.15f, 0.08f, Rgb{200, 40, 30}); }
wire::Points BoxB() { return MakeBoxCluster(0.25f, 0.05f, 0.18f, Rgb{30, 60, 200}); }

class BadInputTest : public testing::SeededServerTest<BadInputTest> {
 public:
  static std::vector<std::pair<std::string, v1::Cloud>> Seeds() {
    return {{"box_a", ClusterCloud(BoxA())}, {"box_b", ClusterCloud(BoxB())}};
  }

 protected:
  v1::ClassifyRequest ValidFrameRequest() {
    v1::ClassifyRequest req;
    *req.mutable_cloud() = FrameCloud(MakeSceneFrame(160, 120));
    return req;
  }
};

TEST_F(BadInputTest, SeededBaselineHoldsTwoObjects) {
  ASSERT_EQ(baseline_->objects.size(), 2u);
  EXPECT_EQ(baseline_->objects[0].first, "box_a");
  EXPECT_EQ(baseline_->objects[1].first, "box_b");
  EXPECT_EQ(baseline_->views, 2u);
}

TEST_F(BadInputTest, EmptyClassifyRequest) {
  v1::ClassifyResponse resp;
  ExpectRejected(server_->Classify({}, &resp), StatusCode::INVALID_ARGUMENT,
                 "cloud is missing");
}

TEST_F(BadInputTest, EmptyAddViewRequest) {
  v1::AddViewResponse resp;
  auto ctx = Ctx();
  ExpectRejected(server_->stub->AddView(ctx.get(), {}, &resp),
                 StatusCode::INVALID_ARGUMENT, "name is empty");
}

TEST_F(BadInputTest, AddViewWithoutCloud) {
  v1::AddViewResponse resp;
  ExpectRejected(server_->AddView("box_c", v1::Cloud(), &resp),
                 StatusCode::INVALID_ARGUMENT, "cloud is missing");
}

TEST_F(BadInputTest, TruncatedDepth) {
  auto req = ValidFrameRequest();
  auto* depth = req.mutable_cloud()->mutable_frame()->mutable_depth();
  depth->resize(depth->size() / 2);
  v1::ClassifyResponse resp;
  ExpectRejected(server_->Classify(req, &resp), StatusCode::INVALID_ARGUMENT,
                 "frame.depth");
}

TEST_F(BadInputTest, ZstdBombDepth) {
  auto req = ValidFrameRequest();
  // 256 MiB of zeros for a 160x120 frame that needs 37.5 KiB.
  req.mutable_cloud()->mutable_frame()->set_depth(ZstdBomb(256u << 20));
  ASSERT_LT(req.cloud().frame().depth().size(), 1u << 20);
  v1::ClassifyResponse resp;
  ExpectRejected(server_->Classify(req, &resp), StatusCode::INVALID_ARGUMENT,
                 "frame.depth");
}

TEST_F(BadInputTest, MismatchedDimensions) {
  auto req = ValidFrameRequest();
  req.mutable_cloud()->mutable_frame()->set_height(100);  // encoded as 120
  v1::ClassifyResponse resp;
  ExpectRejected(server_->Classify(req, &resp), StatusCode::INVALID_ARGUMENT,
                 "frame.depth");
}

TEST_F(BadInputTest, ZeroWidth) {
  auto req = ValidFrameRequest();
  req.mutable_cloud()->mutable_frame()->set_width(0);
  v1::ClassifyResponse resp;
  ExpectRejected(server_->Classify(req, &resp), StatusCode::INVALID_ARGUMENT,
                 "width and height must be > 0");
}

TEST_F(BadInputTest, HugeWidth) {
  auto req = ValidFrameRequest();
  req.mutable_cloud()->mutable_frame()->set_width(100000);
  v1::ClassifyResponse resp;
  ExpectRejected(server_->Classify(req, &resp), StatusCode::INVALID_ARGUMENT,
                 "exceeds the limit");
}

TEST_F(BadInputTest, NanIntrinsics) {
  auto req = ValidFrameRequest();
  req.mutable_cloud()->mutable_frame()->set_fx(std::nanf(""));
  v1::ClassifyResponse resp;
  ExpectRejected(server_->Classify(req, &resp), StatusCode::INVALID_ARGUMENT,
                 "fx, fy");
}

TEST_F(BadInputTest, NegativeDepthUnit) {
  auto req = ValidFrameRequest();
  req.mutable_cloud()->mutable_frame()->set_depth_unit_m(-0.001f);
  v1::ClassifyResponse resp;
  ExpectRejected(server_->Classify(req, &resp), StatusCode::INVALID_ARGUMENT,
                 "depth_unit_m");
}

TEST_F(BadInputTest, UnspecifiedDepthEncoding) {
  auto req = ValidFrameRequest();
  req.mutable_cloud()->mutable_frame()->set_depth_encoding(
      v1::DEPTH_ENCODING_UNSPECIFIED);
  v1::ClassifyResponse resp;
  ExpectRejected(server_->Classify(req, &resp), StatusCode::INVALID_ARGUMENT,
                 "depth_encoding");
}

TEST_F(BadInputTest, UnknownColorEncoding) {
  auto req = ValidFrameRequest();
  req.mutable_cloud()->mutable_frame()->set_color_encoding(
      static_cast<v1::ColorEncoding>(42));
  v1::ClassifyResponse resp;
  ExpectRejected(server_->Classify(req, &resp), StatusCode::INVALID_ARGUMENT,
                 "color_encoding has unknown value 42");
}

TEST_F(BadInputTest, AllDepthZeroFrame) {
  auto frame = MakeSceneFrame(160, 120);
  std::fill(frame.depth.data.begin(), frame.depth.data.end(), 0);
  v1::ClassifyRequest req;
  *req.mutable_cloud() = FrameCloud(frame);
  v1::ClassifyResponse resp;
  ExpectRejected(server_->Classify(req, &resp), StatusCode::INVALID_ARGUMENT,
                 "no valid depth");
}

TEST_F(BadInputTest, ClusterPointCountMismatch) {
  v1::ClassifyRequest req;
  *req.mutable_cloud() = ClusterCloud(BoxA());
  auto* pc = req.mutable_cloud()->mutable_cluster();
  pc->set_point_count(pc->point_count() - 100);
  v1::ClassifyResponse resp;
  ExpectRejected(server_->Classify(req, &resp), StatusCode::INVALID_ARGUMENT,
                 "cluster.data");
}

TEST_F(BadInputTest, ClusterZeroQuantum) {
  v1::ClassifyRequest req;
  *req.mutable_cloud() = ClusterCloud(BoxA());
  req.mutable_cloud()->mutable_cluster()->set_quantum_m(0.0f);
  v1::ClassifyResponse resp;
  ExpectRejected(server_->Classify(req, &resp), StatusCode::INVALID_ARGUMENT,
                 "quantum_m");
}

TEST_F(BadInputTest, ClusterThreeValuePlane) {
  v1::ClassifyRequest req;
  *req.mutable_cloud() = ClusterCloud(BoxA());
  req.mutable_cloud()->mutable_cluster()->mutable_plane()->RemoveLast();
  v1::ClassifyResponse resp;
  ExpectRejected(server_->Classify(req, &resp), StatusCode::INVALID_ARGUMENT,
                 "plane must have 0 or 4 values");
}

TEST_F(BadInputTest, ClusterNanPlane) {
  v1::ClassifyRequest req;
  *req.mutable_cloud() = ClusterCloud(BoxA());
  req.mutable_cloud()->mutable_cluster()->set_plane(1, std::nanf(""));
  v1::ClassifyResponse resp;
  ExpectRejected(server_->Classify(req, &resp), StatusCode::INVALID_ARGUMENT,
                 "non-finite");
}

TEST_F(BadInputTest, UnknownKind) {
  v1::ClassifyRequest req;
  *req.mutable_cloud() = ClusterCloud(BoxA());
  req.mutable_cloud()->set_kind(static_cast<v1::Cloud::Kind>(7));
  v1::ClassifyResponse resp;
  ExpectRejected(server_->Classify(req, &resp), StatusCode::INVALID_ARGUMENT,
                 "kind has unknown value 7");
}

TEST_F(BadInputTest, UnknownMetric) {
  v1::ClassifyRequest req;
  *req.mutable_cloud() = ClusterCloud(BoxA());
  req.mutable_options()->set_metric(static_cast<v1::Metric>(99));
  v1::ClassifyResponse resp;
  ExpectRejected(server_->Classify(req, &resp), StatusCode::INVALID_ARGUMENT,
                 "metric has unknown value 99");
}

TEST_F(BadInputTest, UnknownStages) {
  v1::ClassifyRequest req;
  *req.mutable_cloud() = ClusterCloud(BoxA());
  req.mutable_options()->set_stages(static_cast<v1::Stages>(12));
  v1::ClassifyResponse resp;
  ExpectRejected(server_->Classify(req, &resp), StatusCode::INVALID_ARGUMENT,
                 "stages has unknown value 12");
}

TEST_F(BadInputTest, HugeK) {
  v1::ClassifyRequest req;
  *req.mutable_cloud() = ClusterCloud(BoxA());
  req.mutable_options()->set_k(1000);
  v1::ClassifyResponse resp;
  ExpectRejected(server_->Classify(req, &resp), StatusCode::INVALID_ARGUMENT,
                 "options.k");
}

// k = 0 is the documented default (10), not an error.
TEST_F(BadInputTest, ZeroKMeansDefault) {
  v1::ClassifyRequest req;
  *req.mutable_cloud() = ClusterCloud(BoxA());
  req.mutable_options()->set_k(0);
  req.mutable_options()->set_disable_unknown(true);
  v1::ClassifyResponse resp;
  grpc::Status s = server_->Classify(req, &resp);
  ASSERT_TRUE(s.ok()) << s.error_message();
  ASSERT_EQ(resp.objects_size(), 1);
  EXPECT_EQ(resp.objects(0).label(), "box_a");
  EXPECT_GE(resp.objects(0).candidates_size(), 1);
  EXPECT_EQ(resp.plane_size(), 4);
  EXPECT_TRUE(server_->Take() == *baseline_);
}

TEST_F(BadInputTest, OverlongName) {
  v1::AddViewResponse resp;
  ExpectRejected(server_->AddView(std::string(129, 'n'), ClusterCloud(BoxA()),
                                  &resp),
                 StatusCode::INVALID_ARGUMENT, "129 bytes");
}

TEST_F(BadInputTest, NonUtf8Name) {
  v1::AddViewResponse resp;
  // proto3 refuses to parse this string; the server still says why.
  ExpectRejected(server_->AddView("mug\xff\xfe", ClusterCloud(BoxA()), &resp),
                 StatusCode::INVALID_ARGUMENT, "UTF-8");
}

TEST_F(BadInputTest, ControlCharacterName) {
  v1::AddViewResponse resp;
  ExpectRejected(server_->AddView("mug\nx", ClusterCloud(BoxA()), &resp),
                 StatusCode::INVALID_ARGUMENT, "control character U+000A");
}

TEST_F(BadInputTest, TooMuchMetadata) {
  v1::AddViewRequest req;
  req.set_object("box_c");
  *req.mutable_cloud() = ClusterCloud(BoxA());
  for (int i = 0; i < 33; ++i) {
    (*req.mutable_metadata())["k" + std::to_string(i)] = "v";
  }
  v1::AddViewResponse resp;
  auto ctx = Ctx();
  ExpectRejected(server_->stub->AddView(ctx.get(), req, &resp),
                 StatusCode::INVALID_ARGUMENT, "metadata has 33 entries");
}

TEST_F(BadInputTest, SqlLookingNameRoundTrips) {
  const std::string name = "x'); DROP TABLE views; -- \"%_*";
  v1::AddViewResponse resp;
  grpc::Status s = server_->AddView(name, ClusterCloud(BoxA()), &resp);
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_TRUE(resp.created());
  EXPECT_GT(resp.view_id(), 0);
  Snapshot now = server_->Take();
  EXPECT_EQ(now.views, baseline_->views + 1);
  bool found = false;
  for (const auto& [n, count] : now.objects) found |= (n == name && count == 1);
  EXPECT_TRUE(found) << "the name did not round-trip verbatim";

  v1::DeleteObjectRequest del;
  del.set_name(name);
  v1::DeleteObjectResponse dresp;
  auto ctx = Ctx();
  s = server_->stub->DeleteObject(ctx.get(), del, &dresp);
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_EQ(dresp.views_deleted(), 1u);
  EXPECT_TRUE(server_->Take() == *baseline_);
}

TEST_F(BadInputTest, DuplicateViewIsNotCreatedTwice) {
  v1::AddViewResponse resp;
  grpc::Status s = server_->AddView("box_a", ClusterCloud(BoxA()), &resp);
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_FALSE(resp.created());
  EXPECT_TRUE(server_->Take() == *baseline_);
}

TEST_F(BadInputTest, StreamReportsBadViewsWithoutAborting) {
  auto ctx = Ctx();
  v1::AddViewsResponse summary;
  auto writer = server_->stub->AddViews(ctx.get(), &summary);
  v1::AddViewRequest good, empty_name, bad_utf8;
  good.set_object("box_a");
  *good.mutable_cloud() = ClusterCloud(BoxA());  // a duplicate: no change
  empty_name = good;
  empty_name.set_object("");
  bad_utf8 = good;
  bad_utf8.set_object("\xc3\x28");
  EXPECT_TRUE(writer->Write(empty_name));
  EXPECT_TRUE(writer->Write(good));
  EXPECT_TRUE(writer->Write(bad_utf8));
  writer->WritesDone();
  grpc::Status s = writer->Finish();
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_EQ(summary.received(), 3u);
  EXPECT_EQ(summary.created(), 0u);
  EXPECT_EQ(summary.duplicates(), 1u);
  EXPECT_EQ(summary.failed(), 2u);
  ASSERT_EQ(summary.view_ids_size(), 3);
  EXPECT_EQ(summary.view_ids(0), 0);
  EXPECT_GT(summary.view_ids(1), 0);
  EXPECT_EQ(summary.view_ids(2), 0);
  ASSERT_EQ(summary.errors_size(), 2);
  EXPECT_NE(summary.errors(0).find("view 0: INVALID_ARGUMENT"), std::string::npos)
      << summary.errors(0);
  EXPECT_NE(summary.errors(1).find("view 2: INVALID_ARGUMENT"), std::string::npos)
      << summary.errors(1);
  EXPECT_TRUE(server_->Healthy());
  EXPECT_TRUE(server_->Take() == *baseline_);
}

TEST_F(BadInputTest, DeleteUnknownObject) {
  v1::DeleteObjectRequest req;
  req.set_name("no_such_object");
  v1::DeleteObjectResponse resp;
  auto ctx = Ctx();
  ExpectRejected(server_->stub->DeleteObject(ctx.get(), req, &resp),
                 StatusCode::NOT_FOUND, "no_such_object");
}

TEST_F(BadInputTest, DeleteUnknownView) {
  v1::DeleteViewRequest req;
  req.set_view_id(987654321);
  v1::DeleteViewResponse resp;
  auto ctx = Ctx();
  ExpectRejected(server_->stub->DeleteView(ctx.get(), req, &resp),
                 StatusCode::NOT_FOUND, "987654321");
}

TEST_F(BadInputTest, SceneFrameClassifies) {
  v1::ClassifyResponse resp;
  grpc::Status s = server_->Classify(ValidFrameRequest(), &resp);
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_EQ(resp.plane_size(), 4);
  ASSERT_GE(resp.objects_size(), 1);
  for (int i = 1; i < resp.objects_size(); ++i) {
    EXPECT_GE(resp.objects(i - 1).point_count(), resp.objects(i).point_count());
  }
  EXPECT_TRUE(server_->Take() == *baseline_);
}

// A frame of random depths (fixed seed): nothing in it is an object standing
// on a support (RANSAC may still fit some plane through the noise, so the
// plane is not asserted). Classify answers "no objects" (OK, empty); AddView
// refuses it.
TEST_F(BadInputTest, SceneWithNoPlane) {
  auto frame = MakeSceneFrame(160, 120);
  std::mt19937 rng(4242);
  std::uniform_int_distribution<int> mm(500, 2500);
  for (auto& d : frame.depth.data) d = static_cast<uint16_t>(mm(rng));
  v1::ClassifyRequest req;
  *req.mutable_cloud() = FrameCloud(frame);
  v1::ClassifyResponse resp;
  grpc::Status s = server_->Classify(req, &resp);
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_EQ(resp.objects_size(), 0);
  v1::AddViewResponse add;
  ExpectRejected(server_->AddView("noplane", FrameCloud(frame), &add),
                 StatusCode::INVALID_ARGUMENT, "plane");
  EXPECT_TRUE(server_->Take() == *baseline_);
}

// The table alone (the box is 2 mm, below the smallest object): the plane
// comes back, with no objects; AddView refuses it.
TEST_F(BadInputTest, SceneWithNoObject) {
  auto frame = MakeSceneFrame(160, 120, 0.002f, 0.002f, 0.002f);
  v1::ClassifyRequest req;
  *req.mutable_cloud() = FrameCloud(frame);
  v1::ClassifyResponse resp;
  grpc::Status s = server_->Classify(req, &resp);
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_EQ(resp.objects_size(), 0);
  EXPECT_EQ(resp.plane_size(), 4);
  v1::AddViewResponse add;
  ExpectRejected(server_->AddView("noobject", FrameCloud(frame), &add),
                 StatusCode::INVALID_ARGUMENT, "no object");
  EXPECT_TRUE(server_->Take() == *baseline_);
}

// 10 million points declared (the data is a stub: the count is checked
// before anything is decoded or allocated).
TEST_F(BadInputTest, TenMillionPointCluster) {
  v1::ClassifyRequest req;
  auto* pc = req.mutable_cloud()->mutable_cluster();
  pc->set_point_count(10'000'000);
  pc->set_quantum_m(0.001f);
  pc->set_data(std::string(1024, '\0'));
  v1::ClassifyResponse resp;
  ExpectRejected(server_->Classify(req, &resp), StatusCode::INVALID_ARGUMENT,
                 "limit");
  EXPECT_TRUE(server_->Take() == *baseline_);
}

// A second server with a 1 MiB message limit.
TEST(MessageLimitTest, OversizeMessageIsResourceExhausted) {
  Server server;
  std::string error;
  ASSERT_TRUE(server.Start({"--max-message-mb", "1"}, &error)) << error;
  v1::Cloud cloud;
  cloud.mutable_cluster()->set_point_count(1000);
  cloud.mutable_cluster()->set_quantum_m(0.001f);
  cloud.mutable_cluster()->set_data(std::string(2u << 20, 'x'));
  v1::AddViewResponse resp;
  grpc::Status s = server.AddView("big", cloud, &resp);
  EXPECT_EQ(s.error_code(), StatusCode::RESOURCE_EXHAUSTED) << s.error_message();
  EXPECT_FALSE(s.error_message().empty());
  EXPECT_NE(s.error_message().find("max"), std::string::npos) << s.error_message();
  EXPECT_TRUE(server.Healthy());
  Snapshot now = server.Take();
  EXPECT_TRUE(now.objects.empty());
  EXPECT_EQ(now.views, 0u);
  EXPECT_EQ(server.Stop(), 0);
}

TEST(EmptyDatabaseTest, ClassifyIsFailedPrecondition) {
  Server server;
  std::string error;
  ASSERT_TRUE(server.Start({}, &error)) << error;
  v1::ClassifyRequest req;
  *req.mutable_cloud() = ClusterCloud(BoxA());
  v1::ClassifyResponse resp;
  grpc::Status s = server.Classify(req, &resp);
  EXPECT_EQ(s.error_code(), StatusCode::FAILED_PRECONDITION) << s.error_message();
  EXPECT_NE(s.error_message().find("no objects in the database"),
            std::string::npos)
      << s.error_message();
  EXPECT_TRUE(server.Healthy());
  EXPECT_EQ(server.Take().views, 0u);
  EXPECT_EQ(server.Stop(), 0);
}

// A database written with other descriptor settings is refused at startup
// and accepted again after --reindex, which keeps every view.
TEST(StartupTest, MismatchedDescriptorSettingsNeedReindex) {
  const std::string dir = MakeTempDir();
  ASSERT_FALSE(dir.empty());
  const std::string db_path = dir + "/t.db";
  {
    ServerProcess p;
    ASSERT_TRUE(p.Start(db_path)) << p.log();
    auto channel = grpc::CreateChannel(p.address(),
                                       grpc::InsecureChannelCredentials());
    auto stub = v1::Mugshot::NewStub(channel);
    v1::AddViewRequest req;
    req.set_object("box_a");
    *req.mutable_cloud() = ClusterCloud(BoxA());
    v1::AddViewResponse resp;
    auto ctx = Ctx();
    grpc::Status s = stub->AddView(ctx.get(), req, &resp);
    ASSERT_TRUE(s.ok()) << s.error_message();
    stub.reset();
    channel.reset();
    EXPECT_EQ(p.Stop(), 0);
  }
  {
    auto db = db::Database::Open(db_path);
    ASSERT_TRUE(db.ok()) << db.status();
    ASSERT_TRUE((*db)->PutSetting("descriptor_settings", "{\"other\":1}").ok());
  }
  {
    ServerProcess refused;
    EXPECT_FALSE(refused.Start(db_path));
    EXPECT_NE(refused.log().find("exited with status"), std::string::npos)
        << refused.log();
  }
  {
    ServerProcess reindexed;
    ASSERT_TRUE(reindexed.Start(db_path, {"--reindex"})) << reindexed.log();
    auto channel = grpc::CreateChannel(reindexed.address(),
                                       grpc::InsecureChannelCredentials());
    auto stub = v1::Mugshot::NewStub(channel);
    v1::GetInfoResponse info;
    auto ctx = Ctx();
    ASSERT_TRUE(stub->GetInfo(ctx.get(), {}, &info).ok());
    EXPECT_EQ(info.view_count(), 1u);
    stub.reset();
    channel.reset();
    EXPECT_EQ(reindexed.Stop(), 0);
  }
  {
    auto db = db::Database::Open(db_path);
    ASSERT_TRUE(db.ok()) << db.status();
    auto stored = (*db)->GetSetting("descriptor_settings");
    ASSERT_TRUE(stored.ok());
    ASSERT_TRUE(stored->has_value());
    EXPECT_EQ(**stored, DescriptorOptions{}.Fingerprint());
  }
  std::error_code ec;
  fs::remove_all(dir, ec);
}

}  // namespace
}  // namespace mugshot
