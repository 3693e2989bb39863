// Every request's cost is bounded by its deadline, whatever its points'
// distribution: the real mugshotd, through gRPC, gets degenerate and
// adversarial inputs of growing size (coincident and collinear clusters, a
// box of random points, frames of random depth up to the largest frame it
// accepts), each with a short deadline, and must answer - OK or a canonical
// error - and be free for the next request within the deadline plus 1 s.
//
// The client's own deadline ends a call at its deadline whatever the server
// does, so the call's wall time alone proves nothing. What is measured is
// how long the server's worker stays busy: the server runs one worker per
// pool (--workers 1: one for ordinary requests, one for large inputs), and
// right after each call a cheap probe goes to the same pool; it can start
// only once the hostile call's work has stopped. The probe's answer time,
// from the hostile call's start, less the probe's own time on an idle
// server, is the call's cost ("busy").
//
// MUGSHOT_COST_BOUND_REPEATS=N (default 1) repeats each call N times and
// reports the median; every call is checked.
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <future>
#include <memory>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "mugshot/v1/mugshot.grpc.pb.h"
#include "mugshot/wire/codec.h"
#include "server_stub.h"
#include "synthetic.h"

namespace mugshot {
namespace {

using grpc::StatusCode;
using testing::ClusterCloud;
using testing::FrameCloud;
using testing::Server;
using Clock = std::chrono::steady_clock;

// Every call's deadline, and the slack the issue allows past it.
constexpr double kDeadlineS = 2.0;
constexpr double kSlackS = 1.0;
// The largest frame mugshotd accepts (wire::Limits defaults).
constexpr uint32_t kMaxWidth = 4096;
constexpr uint32_t kMaxHeight = 3072;

double SecondsSince(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

std::unique_ptr<grpc::ClientContext> CtxFor(double seconds) {
  auto ctx = std::make_unique<grpc::ClientContext>();
  ctx->set_deadline(
      std::chrono::system_clock::now() +
      std::chrono::milliseconds(static_cast<int64_t>(seconds * 1000.0)));
  return ctx;
}

int Repeats() {
  const char* env = std::getenv("MUGSHOT_COST_BOUND_REPEATS");
  const int n = env != nullptr ? std::atoi(env) : 1;
  return std::max(n, 1);
}

wire::Points Grey(std::size_t n) {
  wire::Points p;
  p.xyz.reserve(3 * n);
  p.rgb.assign(3 * n, 128);
  return p;
}

// n points in one place.
wire::Points Coincident(std::size_t n) {
  wire::Points p = Grey(n);
  for (std::size_t i = 0; i < n; ++i)
    p.xyz.insert(p.xyz.end(), {0.1f, 0.1f, 1.0f});
  return p;
}

// n points 1 um apart on a line (sent with a 1 um quantum, so they stay
// distinct): every normal's neighbourhood holds ~30000 of them.
wire::Points Collinear(std::size_t n) {
  wire::Points p = Grey(n);
  for (std::size_t i = 0; i < n; ++i) {
    const float t = 1e-6f * static_cast<float>(i);
    p.xyz.insert(p.xyz.end(), {0.1f + 0.6f * t, 0.1f, 1.0f + 0.8f * t});
  }
  return p;
}

// n points uniformly in a 0.3 m cube 1 m ahead (fixed seed).
wire::Points RandomBox(std::size_t n) {
  wire::Points p = Grey(n);
  std::mt19937 rng(20261224);
  std::uniform_real_distribution<float> u(-0.15f, 0.15f);
  for (std::size_t i = 0; i < n; ++i) {
    p.xyz.insert(p.xyz.end(), {u(rng), u(rng), 1.0f + u(rng)});
  }
  return p;
}


// A frame with no depth at all: more than kLargeInputPoints pixels, so it
// goes to the large-input worker, and rejected (INVALID_ARGUMENT) right
// after its decoding: a probe of that worker.
testing::SyntheticFrame EmptyLargeFrame() {
  testing::SyntheticFrame f;
  f.depth.width = 1280;
  f.depth.height = 960;
  f.depth.data.assign(std::size_t{1280} * 960, 0);
  f.intrinsics = {1050.0f, 1050.0f, 640.0f, 480.0f};
  return f;
}

bool IsCanonical(StatusCode c) {
  return c == StatusCode::OK || c == StatusCode::DEADLINE_EXCEEDED ||
         c == StatusCode::INVALID_ARGUMENT ||
         c == StatusCode::RESOURCE_EXHAUSTED;
}

const char* CodeName(StatusCode c) {
  switch (c) {
    case StatusCode::OK:
      return "OK";
    case StatusCode::DEADLINE_EXCEEDED:
      return "DEADLINE_EXCEEDED";
    case StatusCode::INVALID_ARGUMENT:
      return "INVALID_ARGUMENT";
    case StatusCode::RESOURCE_EXHAUSTED:
      return "RESOURCE_EXHAUSTED";
    default:
      return "other";
  }
}

enum class Rpc { kClassify, kClassifyAsScene, kAddView };

const char* RpcName(Rpc r) {
  switch (r) {
    case Rpc::kClassify:
      return "Classify";
    case Rpc::kClassifyAsScene:
      return "Classify(scene)";
    case Rpc::kAddView:
      return "AddView";
  }
  return "?";
}

class CostBoundTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    server_ = new Server;
    std::string error;
    if (!server_->Start({"--workers", "1"}, &error)) {
      setup_error_ = new std::string(error);
      return;
    }
    v1::AddViewResponse r;
    const grpc::Status s =
        server_->AddView("box",
                         ClusterCloud(testing::MakeBoxCluster(
                             0.12f, 0.15f, 0.08f, testing::Rgb{200, 40, 30})),
                         &r);
    if (!s.ok()) {
      setup_error_ = new std::string("seeding: " + s.error_message());
      return;
    }
    // The probes' own cost on an idle server, taken off every measurement.
    for (const bool large : {false, true}) {
      std::vector<double> t;
      for (int i = 0; i < 3; ++i) {
        const auto t0 = Clock::now();
        Probe(large);
        t.push_back(SecondsSince(t0));
      }
      std::sort(t.begin(), t.end());
      probe_s_[large] = t[1];
    }
    std::printf(
        "[figure] cost bound: probes alone %.3f s (ordinary worker), "
        "%.3f s (large-input worker)\n",
        probe_s_[0], probe_s_[1]);
  }
  static void TearDownTestSuite() {
    if (server_ != nullptr && server_->process.port() > 0) {
      EXPECT_EQ(server_->Stop(), 0) << "mugshotd did not exit cleanly";
    }
    delete server_;
    delete setup_error_;
    server_ = nullptr;
    setup_error_ = nullptr;
  }
  void SetUp() override {
    if (setup_error_ != nullptr) FAIL() << *setup_error_;
  }

  // A cheap request for the large-input worker (`large`) or the ordinary
  // one; returns once it is answered.
  static void Probe(bool large) {
    auto ctx = CtxFor(60.0);
    v1::ClassifyRequest req;
    v1::ClassifyResponse resp;
    grpc::Status s;
    if (large) {
      static const v1::Cloud empty = FrameCloud(EmptyLargeFrame());
      *req.mutable_cloud() = empty;
      s = server_->stub->Classify(ctx.get(), req, &resp);
      EXPECT_EQ(s.error_code(), StatusCode::INVALID_ARGUMENT)
          << s.error_message();
    } else {
      static const v1::Cloud box = ClusterCloud(testing::MakeBoxCluster(
          0.12f, 0.15f, 0.08f, testing::Rgb{200, 40, 30}));
      *req.mutable_cloud() = box;
      s = server_->stub->Classify(ctx.get(), req, &resp);
      EXPECT_TRUE(s.ok()) << s.error_message();
    }
  }

  // Sends `cloud` by `rpc` with kDeadlineS, then probes its worker; checks
  // the status and both times; returns the median, over Repeats(), of the
  // time until the worker was free.
  static double Check(const std::string& input, std::size_t points, Rpc rpc,
                      const v1::Cloud& cloud) {
    v1::ClassifyRequest classify;
    v1::AddViewRequest add;
    if (rpc == Rpc::kAddView) {
      add.set_object("hostile");
      *add.mutable_cloud() = cloud;
    } else {
      *classify.mutable_cloud() = cloud;
      if (rpc == Rpc::kClassifyAsScene) {
        classify.mutable_cloud()->set_kind(v1::Cloud::KIND_SCENE);
      }
    }
    // AddView always runs on the ordinary worker (service.cc).
    const bool large =
        rpc != Rpc::kAddView && points > 2u * 640u * 480u;  // kLargeInputPoints
    std::vector<double> busy;
    grpc::Status s;
    double call_s = 0.0;
    for (int i = 0; i < Repeats(); ++i) {
      auto ctx = CtxFor(kDeadlineS);
      const auto t0 = Clock::now();
      if (rpc == Rpc::kAddView) {
        v1::AddViewResponse resp;
        s = server_->stub->AddView(ctx.get(), add, &resp);
      } else {
        v1::ClassifyResponse resp;
        s = server_->stub->Classify(ctx.get(), classify, &resp);
      }
      call_s = SecondsSince(t0);
      Probe(large);
      busy.push_back(SecondsSince(t0) - probe_s_[large]);
      const std::string what =
          input + " " + std::to_string(points) + " points, " + RpcName(rpc);
      EXPECT_TRUE(IsCanonical(s.error_code()))
          << what << ": " << s.error_code() << " " << s.error_message();
      EXPECT_LE(call_s, kDeadlineS + kSlackS) << what;
      EXPECT_LE(busy.back(), kDeadlineS + kSlackS)
          << what << ": the server worked on it " << busy.back() << " s ("
          << s.error_code() << " " << s.error_message() << ")";
    }
    std::sort(busy.begin(), busy.end());
    const double median = busy[busy.size() / 2];
    std::printf(
        "[figure] cost bound: %-16s %9zu points %-16s %-18s "
        "call %.2f s, busy %.2f s (median of %zu)\n",
        input.c_str(), points, RpcName(rpc), CodeName(s.error_code()), call_s,
        median, busy.size());
    std::fflush(stdout);
    return median;
  }

  static void CheckClusters(
      const std::string& input,
      const std::function<wire::Points(std::size_t)>& make, float quantum_m,
      const std::vector<std::size_t>& sizes = {10'000, 40'000, 160'000,
                                               640'000}) {
    for (const std::size_t n : sizes) {
      const v1::Cloud cloud = ClusterCloud(make(n), quantum_m, false);
      for (const Rpc rpc :
           {Rpc::kClassify, Rpc::kClassifyAsScene, Rpc::kAddView}) {
        Check(input, n, rpc, cloud);
      }
      EXPECT_TRUE(server_->Healthy());
    }
  }

  static inline Server* server_ = nullptr;
  static inline std::string* setup_error_ = nullptr;
  // Probe(large)'s time on an idle server, indexed by `large`.
  static inline double probe_s_[2] = {0.0, 0.0};
};

TEST_F(CostBoundTest, CoincidentClustersOfGrowingSize) {
  CheckClusters("coincident", Coincident, 0.001f);
}

TEST_F(CostBoundTest, CollinearClustersOfGrowingSize) {
  CheckClusters("collinear", Collinear, 1e-6f);
}

TEST_F(CostBoundTest, RandomClustersOfGrowingSize) {
  CheckClusters("random", RandomBox, 0.001f);
}

// Random clusters up to the largest the server accepts (5M points): AddView's
// cluster path stops at its deadline between its stages and inside the
// descriptors' loops.
TEST_F(CostBoundTest, RandomClustersUpToTheLargestAccepted) {
  CheckClusters("random", RandomBox, 0.001f, {2'560'000, 5'000'000});
}

// Up to the largest frame accepted: 12.6M pixels of random depth.
TEST_F(CostBoundTest, RandomDepthFramesUpToTheLargestAccepted) {
  const std::pair<uint32_t, uint32_t> sizes[] = {{320, 240},
                                                 {640, 480},
                                                 {1280, 960},
                                                 {2560, 1920},
                                                 {kMaxWidth, kMaxHeight}};
  for (const auto& [w, h] : sizes) {
    const v1::Cloud cloud = FrameCloud(testing::RandomDepthFrame(w, h, 20261224));
    const std::string input = std::to_string(w) + "x" + std::to_string(h);
    for (const Rpc rpc : {Rpc::kClassify, Rpc::kAddView}) {
      Check("frame " + input, std::size_t{w} * h, rpc, cloud);
    }
    EXPECT_TRUE(server_->Healthy());
  }
}

// Two of the largest random-depth frames, with a deadline long enough to
// hold the large-input worker and its queue, beside an ordinary VGA frame
// on a server of two workers: the VGA frame is answered, OK, within 3 s.
TEST(CostBoundBesideTest, AnOrdinaryFrameAnswersBesideTwoHostileOnes) {
  Server s;
  std::string error;
  ASSERT_TRUE(s.Start({"--workers", "2"}, &error)) << error;
  v1::AddViewResponse added;
  ASSERT_TRUE(s.AddView("box",
                        ClusterCloud(testing::MakeBoxCluster(
                            0.12f, 0.15f, 0.08f, testing::Rgb{200, 40, 30})),
                        &added)
                  .ok());
  v1::ClassifyRequest noisy;
  *noisy.mutable_cloud() = FrameCloud(testing::RandomDepthFrame(kMaxWidth, kMaxHeight, 20261224));
  v1::ClassifyRequest normal;
  *normal.mutable_cloud() = FrameCloud(testing::MakeSceneFrame(640, 480));

  std::vector<std::unique_ptr<grpc::ClientContext>> contexts;
  std::vector<std::future<grpc::Status>> hostile;
  for (int i = 0; i < 2; ++i) {
    contexts.push_back(CtxFor(60.0));
    grpc::ClientContext* ctx = contexts.back().get();
    hostile.push_back(std::async(std::launch::async, [&s, &noisy, ctx] {
      v1::ClassifyResponse resp;
      return s.stub->Classify(ctx, noisy, &resp);
    }));
  }
  // Long enough for both to arrive (the frame is ~20 MB) and one to start.
  std::this_thread::sleep_for(std::chrono::milliseconds(1000));
  const auto t0 = Clock::now();
  v1::ClassifyResponse resp;
  auto ctx = CtxFor(3.0);
  const grpc::Status st = s.stub->Classify(ctx.get(), normal, &resp);
  const double normal_s = SecondsSince(t0);
  std::printf(
      "[figure] cost bound: VGA beside two %ux%u random-depth frames: "
      "%.2f s\n",
      kMaxWidth, kMaxHeight, normal_s);
  EXPECT_TRUE(st.ok()) << st.error_code() << " " << st.error_message();
  EXPECT_EQ(resp.objects_size(), 1);
  EXPECT_LE(normal_s, 3.0);
  // Cancelled by their client: the server stops them at its next poll.
  for (auto& c : contexts) c->TryCancel();
  for (auto& h : hostile) {
    const grpc::Status hs = h.get();
    EXPECT_TRUE(hs.error_code() == StatusCode::CANCELLED ||
                IsCanonical(hs.error_code()))
        << hs.error_code() << " " << hs.error_message();
  }
  EXPECT_TRUE(s.Healthy());
  EXPECT_EQ(s.Stop(), 0);
}

}  // namespace
}  // namespace mugshot
