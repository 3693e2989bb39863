// Hostile requests, round two, against the real mugshotd: names that would
// brick the database or forge log lines, and inputs whose cost no deadline
// bounded (coincident and collinear clouds, large frames of random depth).
// Each asserts the exact status, a live server and an unchanged database.
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <csignal>
#include <chrono>
#include <future>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "mugshot/db/database.h"
#include "mugshot/v1/mugshot.grpc.pb.h"
#include "mugshot/wire/codec.h"
#include "server_stub.h"
#include "synthetic.h"

namespace mugshot {
namespace {

using grpc::StatusCode;
using testing::ClusterCloud;
using testing::Ctx;
using testing::FrameCloud;
using testing::MakeBoxCluster;
using testing::Rgb;
using testing::Server;
using testing::Snapshot;
using Clock = std::chrono::steady_clock;

wire::Points Box() {
  return MakeBoxCluster(0.12f, 0.15f, 0.08f, Rgb{200, 40, 30});
}

double SecondsSince(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

std::unique_ptr<grpc::ClientContext> CtxFor(double seconds) {
  auto ctx = std::make_unique<grpc::ClientContext>();
  ctx->set_deadline(std::chrono::system_clock::now() +
                    std::chrono::milliseconds(
                        static_cast<int64_t>(seconds * 1000.0)));
  return ctx;
}

// n points: all at one place (coincident), or 0.1 um apart on a line.
wire::Points Degenerate(std::size_t n, bool collinear) {
  wire::Points p;
  p.xyz.reserve(3 * n);
  p.rgb.assign(3 * n, 128);
  for (std::size_t i = 0; i < n; ++i) {
    p.xyz.push_back(0.1f);
    p.xyz.push_back(0.1f);
    p.xyz.push_back(collinear ? 1.0f + 1e-7f * static_cast<float>(i) : 1.0f);
  }
  return p;
}

class HostileTest : public testing::SeededServerTest<HostileTest> {
 public:
  static std::vector<std::pair<std::string, v1::Cloud>> Seeds() {
    return {{"box", ClusterCloud(Box())}};
  }
};

// "unknown" is what Classify answers for an unrecognised object; stored as
// a name it made the view unindexable and the database unloadable.
TEST_F(HostileTest, TheReservedNameIsRefusedBeforeAnythingIsStored) {
  for (const char* name : {"unknown", "Unknown", "UNKNOWN"}) {
    v1::AddViewResponse resp;
    ExpectRejected(server_->AddView(name, ClusterCloud(Box()), &resp),
                   StatusCode::INVALID_ARGUMENT, "reserved");
  }
  auto ctx = Ctx();
  v1::AddViewsResponse summary;
  auto writer = server_->stub->AddViews(ctx.get(), &summary);
  v1::AddViewRequest req;
  req.set_object("unknown");
  *req.mutable_cloud() = ClusterCloud(Box());
  EXPECT_TRUE(writer->Write(req));
  writer->WritesDone();
  ASSERT_TRUE(writer->Finish().ok());
  EXPECT_EQ(summary.created(), 0u);
  EXPECT_EQ(summary.failed(), 1u);
  ASSERT_EQ(summary.errors_size(), 1);
  EXPECT_NE(summary.errors(0).find("reserved"), std::string::npos)
      << summary.errors(0);
  EXPECT_TRUE(server_->Take() == *baseline_);
}

TEST_F(HostileTest, NamesThatPrintAlikeOrHideCharactersAreRefused) {
  const std::pair<std::string, const char*> cases[] = {
      {" ", "white space"},
      {"   ", "white space"},
      {" box", "white space"},
      {"box ", "white space"},
      {"gel\xe2\x80\xae" "exe", "U+202E"},
      {"bo\xe2\x80\x8bx", "U+200B"},
      {"\xe2\x80\x8b", "U+200B"},
  };
  for (const auto& [name, reason] : cases) {
    v1::AddViewResponse resp;
    ExpectRejected(server_->AddView(name, ClusterCloud(Box()), &resp),
                   StatusCode::INVALID_ARGUMENT, reason);
  }
}

grpc::Status DeleteObject(Server* s, const std::string& name) {
  v1::DeleteObjectRequest req;
  req.set_name(name);
  v1::DeleteObjectResponse resp;
  auto ctx = Ctx();
  return s->stub->DeleteObject(ctx.get(), req, &resp);
}

TEST_F(HostileTest, DeleteObjectValidatesTheNameAndNeverEchoesItWhole) {
  ExpectRejected(DeleteObject(server_, "a\nforged log line"),
                 StatusCode::INVALID_ARGUMENT, "control character U+000A");
  ExpectRejected(DeleteObject(server_, "\x1b[2Jbox"),
                 StatusCode::INVALID_ARGUMENT, "control character U+001B");
  // 10 KB: refused by its length, not by gRPC's metadata limit.
  ExpectRejected(DeleteObject(server_, std::string(10000, 'n')),
                 StatusCode::INVALID_ARGUMENT, "10000 bytes long");
  // The longest valid name that is not stored: NOT_FOUND, quoted shortened.
  const grpc::Status s = DeleteObject(server_, std::string(128, 'm'));
  ExpectRejected(s, StatusCode::NOT_FOUND, "...(128 bytes)");
  EXPECT_LT(s.error_message().size(), 200u) << s.error_message();
}

// Every point in one place, or on a line: every point neighbours every
// other, which made the normals' cost grow with the square of the count.
// Each call must answer (here: the cluster has no surface) well within its
// deadline, Classify and AddView alike.
TEST_F(HostileTest, DegenerateClustersAnswerWithinTheirDeadline) {
  for (const bool collinear : {false, true}) {
    const v1::Cloud cloud =
        ClusterCloud(Degenerate(1'000'000, collinear), 0.001f, false);
    constexpr double kDeadline = 10.0;
    // Each call answers INVALID_ARGUMENT before its deadline.
    auto answers_in_time = [&](auto call) {
      auto ctx = CtxFor(kDeadline);
      const auto t0 = Clock::now();
      const grpc::Status s = call(ctx.get());
      EXPECT_LT(SecondsSince(t0), kDeadline) << "collinear=" << collinear;
      ExpectRejected(s, StatusCode::INVALID_ARGUMENT, "cluster");
    };
    v1::ClassifyRequest classify;
    *classify.mutable_cloud() = cloud;
    classify.mutable_cloud()->set_kind(v1::Cloud::KIND_CLUSTER);
    answers_in_time([&](grpc::ClientContext* ctx) {
      v1::ClassifyResponse resp;
      return server_->stub->Classify(ctx, classify, &resp);
    });
    v1::AddViewRequest add;
    add.set_object("degenerate");
    *add.mutable_cloud() = cloud;
    answers_in_time([&](grpc::ClientContext* ctx) {
      v1::AddViewResponse resp;
      return server_->stub->AddView(ctx, add, &resp);
    });
  }
}

// A 960 x 720 frame of random depth costs seconds to segment. Sent with a
// short deadline, the server must stop working on it at that deadline: a
// second large frame queued behind it (large frames share one worker) is
// then answered soon after, not after the whole first frame.
TEST_F(HostileTest, ALargeNoisyFrameStopsAtItsDeadline) {
  v1::ClassifyRequest noisy;
  *noisy.mutable_cloud() =
      FrameCloud(testing::RandomDepthFrame(960, 720, 20261221));
  v1::ClassifyRequest scene;
  *scene.mutable_cloud() = FrameCloud(testing::MakeSceneFrame(960, 720));

  // What the noisy frame costs when it may finish, as the yardstick.
  const auto t_full = Clock::now();
  {
    v1::ClassifyResponse resp;
    auto ctx = CtxFor(120.0);
    ASSERT_TRUE(server_->stub->Classify(ctx.get(), noisy, &resp).ok());
  }
  const double full_s = SecondsSince(t_full);
  const double deadline_s = full_s / 4.0;

  const auto t0 = Clock::now();
  auto first = std::async(std::launch::async, [&] {
    v1::ClassifyResponse resp;
    auto ctx = CtxFor(deadline_s);
    return server_->stub->Classify(ctx.get(), noisy, &resp);
  });
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  v1::ClassifyResponse resp;
  auto ctx = CtxFor(120.0);
  const grpc::Status s = server_->stub->Classify(ctx.get(), scene, &resp);
  const double second_s = SecondsSince(t0);
  const grpc::Status f = first.get();
  EXPECT_EQ(f.error_code(), StatusCode::DEADLINE_EXCEEDED) << f.error_message();
  ASSERT_TRUE(s.ok()) << s.error_message();
  ASSERT_EQ(resp.objects_size(), 1);
  // Had the first frame run to its end, the second would wait full_s.
  EXPECT_LT(second_s, deadline_s + 0.5 * full_s)
      << "noisy frame alone " << full_s << " s, deadline " << deadline_s
      << " s";
  EXPECT_TRUE(server_->Healthy());
}

// Two large hostile frames hold the large-frame worker and its queue; an
// ordinary VGA frame sent beside them is still answered at once.
TEST_F(HostileTest, AnOrdinaryFrameIsAnsweredBesideTwoLargeHostileOnes) {
  v1::ClassifyRequest noisy;
  *noisy.mutable_cloud() =
      FrameCloud(testing::RandomDepthFrame(1280, 960, 20261221));
  std::vector<std::future<grpc::Status>> hostile;
  for (int i = 0; i < 2; ++i) {
    hostile.push_back(std::async(std::launch::async, [&] {
      v1::ClassifyResponse resp;
      auto ctx = CtxFor(4.0);
      return server_->stub->Classify(ctx.get(), noisy, &resp);
    }));
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  v1::ClassifyRequest req;
  *req.mutable_cloud() = FrameCloud(testing::MakeSceneFrame(640, 480));
  v1::ClassifyResponse resp;
  auto ctx = CtxFor(3.0);
  const grpc::Status s = server_->stub->Classify(ctx.get(), req, &resp);
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_EQ(resp.objects_size(), 1);
  // Each ran out of time on the large-frame worker or waiting for it.
  for (auto& h : hostile) {
    EXPECT_EQ(h.get().error_code(), StatusCode::DEADLINE_EXCEEDED);
  }
}

// A server with one stored view and --shutdown-grace-s `grace`, a frame of
// random depth, and how long that frame takes it alone (the yardstick for
// when SIGTERM comes).
struct ShutdownCase {
  Server s;
  v1::ClassifyRequest frame;
  double alone_s = 0.0;

  void Start(const std::string& grace, uint32_t width, uint32_t height) {
    std::string error;
    ASSERT_TRUE(s.Start({"--workers", "2", "--shutdown-grace-s", grace},
                        &error))
        << error;
    v1::AddViewResponse added;
    ASSERT_TRUE(s.AddView("box", ClusterCloud(Box()), &added).ok());
    *frame.mutable_cloud() =
        FrameCloud(testing::RandomDepthFrame(width, height, 20261221));
    const auto t0 = Clock::now();
    v1::ClassifyResponse resp;
    auto ctx = CtxFor(120.0);
    ASSERT_TRUE(s.stub->Classify(ctx.get(), frame, &resp).ok());
    alone_s = SecondsSince(t0);
  }

  // Sends the frame again, and SIGTERM `share` of alone_s later; returns
  // the call's status.
  grpc::Status ClassifyThenTerminate(double share) {
    auto call = std::async(std::launch::async, [this] {
      v1::ClassifyResponse resp;
      auto ctx = CtxFor(120.0);
      return s.stub->Classify(ctx.get(), frame, &resp);
    });
    std::this_thread::sleep_for(
        std::chrono::milliseconds(static_cast<int64_t>(1000 * alone_s * share)));
    EXPECT_EQ(kill(s.process.pid(), SIGTERM), 0);
    return call.get();
  }
};

// SIGTERM while a Classify runs: within --shutdown-grace-s the call is
// answered, the process exits 0, and the database opens again with its
// views (issue 23 item 6).
TEST(ShutdownTest, SigtermLetsAnInFlightClassifyFinishAndExitsCleanly) {
  ShutdownCase c;
  ASSERT_NO_FATAL_FAILURE(c.Start("120", 640, 480));
  const grpc::Status st = c.ClassifyThenTerminate(1.0 / 3.0);
  EXPECT_TRUE(st.ok()) << st.error_code() << " " << st.error_message();
  // The idle channel would hold the graceful shutdown; Stop drops it and
  // waits for the exit.
  EXPECT_EQ(c.s.Stop(), 0) << "mugshotd did not exit cleanly";

  // A new server on the same file serves the stored view.
  testing::ServerProcess again;
  ASSERT_TRUE(again.Start(c.s.dir + "/t.db")) << again.log();
  auto stub = v1::Mugshot::NewStub(grpc::CreateChannel(
      again.address(), grpc::InsecureChannelCredentials()));
  v1::ListObjectsResponse list;
  auto ctx = CtxFor(30.0);
  ASSERT_TRUE(stub->ListObjects(ctx.get(), {}, &list).ok());
  ASSERT_EQ(list.objects_size(), 1);
  EXPECT_EQ(list.objects(0).name(), "box");
  EXPECT_EQ(list.objects(0).view_count(), 1u);
  stub.reset();
  EXPECT_EQ(again.Stop(), 0);
}

// Past the grace period the running call is cancelled, and the process
// still exits 0, well before the call would have finished.
TEST(ShutdownTest, SigtermPastTheGracePeriodCancelsTheCallAndExitsCleanly) {
  ShutdownCase c;
  ASSERT_NO_FATAL_FAILURE(c.Start("0.2", 960, 720));
  const auto t0 = Clock::now();
  const grpc::Status st = c.ClassifyThenTerminate(0.2);
  EXPECT_FALSE(st.ok());
  EXPECT_EQ(c.s.Stop(), 0) << "mugshotd did not exit cleanly";
  // SIGTERM at 0.2 alone_s, the grace 0.2 s, then the cancelled call stops
  // at its next poll: far sooner than the 1.0 alone_s the call would take.
  EXPECT_LT(SecondsSince(t0), 0.2 + 0.8 * c.alone_s)
      << "the frame alone takes " << c.alone_s << " s";
}

// A database an older version wrote, with a view stored under the reserved
// name: the server starts, serves every other view, and DeleteView repairs
// it.
TEST(HostileStartupTest, AnUnindexableRowIsSkippedAndCanBeDeleted) {
  Server writer;
  std::string error;
  ASSERT_TRUE(writer.Start({}, &error)) << error;
  v1::AddViewResponse added;
  ASSERT_TRUE(writer.AddView("box", ClusterCloud(Box()), &added).ok());
  const std::string db_path = writer.dir + "/t.db";
  ASSERT_EQ(writer.Stop(), 0);
  int64_t bad_id = 0;
  {
    auto db = db::Database::Open(db_path);
    ASSERT_TRUE(db.ok()) << db.status();
    std::vector<db::StoredView> rows;
    ASSERT_TRUE((*db)
                    ->ForEachView(true, [&](db::StoredView&& v) {
                      rows.push_back(std::move(v));
                    })
                    .ok());
    ASSERT_EQ(rows.size(), 1u);
    db::StoredView v = rows[0];
    v.object = "unknown";  // what older versions let AddView store
    v.content_hash = "older-version";
    auto r = (*db)->AddViews({v});
    ASSERT_TRUE(r.ok()) << r.status();
    ASSERT_TRUE((*r)[0].ok());
    bad_id = (*r)[0]->view_id;
  }
  testing::ServerProcess restarted;
  ASSERT_TRUE(restarted.Start(db_path)) << restarted.log();
  auto channel = grpc::CreateChannel(restarted.address(),
                                     grpc::InsecureChannelCredentials());
  auto stub = v1::Mugshot::NewStub(channel);
  v1::ClassifyRequest req;
  *req.mutable_cloud() = ClusterCloud(Box());
  v1::ClassifyResponse resp;
  auto ctx = Ctx();
  ASSERT_TRUE(stub->Classify(ctx.get(), req, &resp).ok());
  ASSERT_EQ(resp.objects_size(), 1);
  EXPECT_EQ(resp.objects(0).label(), "box");

  v1::DeleteViewRequest del;
  del.set_view_id(bad_id);
  v1::DeleteViewResponse del_resp;
  auto ctx2 = Ctx();
  ASSERT_TRUE(stub->DeleteView(ctx2.get(), del, &del_resp).ok());
  v1::GetInfoResponse info;
  auto ctx3 = Ctx();
  ASSERT_TRUE(stub->GetInfo(ctx3.get(), {}, &info).ok());
  EXPECT_EQ(info.view_count(), 1u);
  stub.reset();
  channel.reset();
  EXPECT_EQ(restarted.Stop(), 0);
}

}  // namespace
}  // namespace mugshot
