// Access control of mugshotd against the real binary (issue 6, "Access"):
// TLS and mutual TLS with certificates made here by the openssl CLI, bearer
// tokens with read and write roles, start-up refusal of bad files, and the
// CLI's --tls-ca / --token-file / MUGSHOT_TOKEN. Every refused call is
// checked for its exact status code and for leaving the database unchanged.
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <signal.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "client_views.h"
#include "mugshot/client/client.h"
#include "server_process.h"

namespace mugshot::client {
namespace {

namespace fs = std::filesystem;
using ::mugshot::testing::ProcessResult;
using ::mugshot::testing::RunProcess;
using ::mugshot::testing::ServerProcess;
using ::mugshot::testing::Shape;
using ::mugshot::testing::SyntheticView;
using ::mugshot::testing::TempDir;

constexpr char kReadToken[] = "r3ad-0123456789abcdef0123456789abcdef";
constexpr char kWriteToken[] = "wr1te-fedcba9876543210fedcba9876543210";
constexpr char kOpenssl[] = "/usr/bin/openssl";

fs::path CliPath() {
  return fs::path(MUGSHOT_BINARY_DIR) / "client" / "cli" / "mugshot";
}

bool Contains(const std::string& hay, const std::string& needle) {
  return hay.find(needle) != std::string::npos;
}

void WriteFile(const fs::path& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
}

CloudInput Cluster(Shape shape, uint32_t seed) {
  return ::mugshot::testing::ClusterOf(shape, seed);
}

// A CA, a server certificate for IP:127.0.0.1 and DNS:localhost and a client
// certificate, both signed by the CA, plus a rogue CA with its own client
// certificate. EC P-256 keys: quick to make.
class Pki {
 public:
  explicit Pki(const fs::path& dir) : dir_(dir) {}

  bool Make(std::string* error) {
    WriteFile(dir_ / "server.ext",
              "subjectAltName=IP:127.0.0.1,DNS:localhost\n"
              "basicConstraints=CA:FALSE\n"
              "keyUsage=digitalSignature,keyEncipherment\n"
              "extendedKeyUsage=serverAuth\n");
    WriteFile(dir_ / "client.ext",
              "basicConstraints=CA:FALSE\n"
              "keyUsage=digitalSignature\n"
              "extendedKeyUsage=clientAuth\n");
    return MakeCa("ca", error) && MakeCa("rogue_ca", error) &&
           MakeLeaf("server", "ca", "server.ext", "/CN=localhost", error) &&
           MakeLeaf("client", "ca", "client.ext", "/CN=robot-1", error) &&
           MakeLeaf("rogue_client", "rogue_ca", "client.ext", "/CN=intruder",
                    error);
  }

  std::string Path(const std::string& name) const {
    return (dir_ / name).string();
  }

 private:
  bool Run(std::vector<std::string> argv, std::string* error) {
    argv.insert(argv.begin(), kOpenssl);
    ProcessResult r = RunProcess(argv, {}, std::chrono::seconds(60));
    if (r.exit_code == 0) return true;
    *error = "openssl failed (" + std::to_string(r.exit_code) + "): " + r.err;
    return false;
  }
  bool MakeCa(const std::string& name, std::string* error) {
    return Run({"req", "-x509", "-newkey", "ec", "-pkeyopt",
                "ec_paramgen_curve:prime256v1", "-nodes", "-keyout",
                Path(name + ".key"), "-out", Path(name + ".pem"), "-days", "2",
                "-subj", "/CN=mugshot test " + name, "-addext",
                "basicConstraints=critical,CA:TRUE", "-addext",
                "keyUsage=critical,keyCertSign,cRLSign"},
               error);
  }
  bool MakeLeaf(const std::string& name, const std::string& ca,
                const std::string& ext, const std::string& subject,
                std::string* error) {
    return Run({"req", "-newkey", "ec", "-pkeyopt",
                "ec_paramgen_curve:prime256v1", "-nodes", "-keyout",
                Path(name + ".key"), "-out", Path(name + ".csr"), "-subj",
                subject},
               error) &&
           Run({"x509", "-req", "-in", Path(name + ".csr"), "-CA",
                Path(ca + ".pem"), "-CAkey", Path(ca + ".key"), "-set_serial",
                name == "server" ? "2" : "3", "-days", "2", "-extfile",
                Path(ext), "-out", Path(name + ".pem")},
               error);
  }

  fs::path dir_;
};

class AccessTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_FALSE(tmp_.path().empty());
    ASSERT_TRUE(fs::exists(::mugshot::testing::MugshotdPath()))
        << ::mugshot::testing::MugshotdPath() << " not built";
    db_ = tmp_.path() / "t.db";
    tokens_ = (tmp_.path() / "tokens").string();
    WriteFile(tokens_,
              "# robots classify, the trainer uploads\n"
              "read  " +
                  std::string(kReadToken) +
                  "\n"
                  "\n"
                  "write " +
                  std::string(kWriteToken) + "\n");
  }
  void TearDown() override {
    if (server_.running()) EXPECT_EQ(server_.Stop(), 0) << server_.log();
  }

  // Certificates on demand: only the TLS cases need openssl.
  void MakePki() {
    ASSERT_TRUE(fs::exists(kOpenssl))
        << kOpenssl << " is needed (apt install openssl)";
    std::string error;
    ASSERT_TRUE(pki_.Make(&error)) << error;
  }
  void StartServer(const std::vector<std::string>& flags) {
    ASSERT_TRUE(server_.Start(db_, flags)) << server_.log();
  }
  std::vector<std::string> TlsFlags() const {
    return {"--tls-cert", pki_.Path("server.pem"), "--tls-key",
            pki_.Path("server.key")};
  }
  std::unique_ptr<Client> Make(ClientOptions options) const {
    options.timeout = std::chrono::milliseconds(20'000);
    return Client::Create(server_.address(), options);
  }
  ClientOptions Tls() const {
    ClientOptions o;
    o.tls.root_ca = pki_.Path("ca.pem");
    return o;
  }
  static ClientOptions WithToken(const char* token, ClientOptions o = {}) {
    o.bearer_token = token;
    return o;
  }
  // Runs mugshotd to completion (it must refuse to start).
  ProcessResult RunServer(const std::vector<std::string>& flags) {
    std::vector<std::string> argv = {::mugshot::testing::MugshotdPath(),
                                     "--listen", "127.0.0.1:0", "--db",
                                     (tmp_.path() / "refused.db").string()};
    argv.insert(argv.end(), flags.begin(), flags.end());
    return RunProcess(argv, {}, std::chrono::seconds(60));
  }
  std::map<std::string, uint32_t> ViewCounts(const Client& c) {
    return ::mugshot::testing::ViewCounts(c);
  }

  TempDir tmp_;
  Pki pki_{tmp_.path()};
  fs::path db_;
  std::string tokens_;
  ServerProcess server_;
};

// ------------------------------------------------------------------- TLS

TEST_F(AccessTest, TlsClientTalksToTlsServer) {
  ASSERT_NO_FATAL_FAILURE(MakePki());
  ASSERT_NO_FATAL_FAILURE(StartServer(TlsFlags()));
  auto client = Make(Tls());
  StatusOr<HealthStatus> h = client->CheckHealth();
  ASSERT_TRUE(h.ok()) << h.status() << server_.log();
  EXPECT_EQ(*h, HealthStatus::kServing);
  StatusOr<std::vector<ObjectInfo>> list = client->ListObjects();
  ASSERT_TRUE(list.ok()) << list.status();
  EXPECT_TRUE(list->empty());
  // The certificate's DNS name verifies too.
  ClientOptions named = Tls();
  named.tls.server_name_override = "localhost";
  EXPECT_TRUE(Make(named)->ListObjects().ok());
  // PEM text instead of a path.
  ClientOptions inline_pem;
  std::ifstream in(pki_.Path("ca.pem"));
  inline_pem.tls.root_ca.assign(std::istreambuf_iterator<char>(in), {});
  EXPECT_TRUE(Make(inline_pem)->ListObjects().ok());
  EXPECT_TRUE(Contains(server_.log(), "access: TLS, no token required"))
      << server_.log();
}

TEST_F(AccessTest, PlaintextClientToTlsServerIsUnavailable) {
  ASSERT_NO_FATAL_FAILURE(MakePki());
  ASSERT_NO_FATAL_FAILURE(StartServer(TlsFlags()));
  auto client = Make({});
  EXPECT_EQ(client->ListObjects().status().code(), StatusCode::kUnavailable);
  EXPECT_EQ(client->CheckHealth().status().code(), StatusCode::kUnavailable);
}

TEST_F(AccessTest, TlsClientToPlaintextServerIsUnavailable) {
  ASSERT_NO_FATAL_FAILURE(MakePki());
  ASSERT_NO_FATAL_FAILURE(StartServer({}));
  EXPECT_EQ(Make(Tls())->ListObjects().status().code(),
            StatusCode::kUnavailable);
}

TEST_F(AccessTest, WrongCaOrWrongNameIsUnavailable) {
  ASSERT_NO_FATAL_FAILURE(MakePki());
  ASSERT_NO_FATAL_FAILURE(StartServer(TlsFlags()));
  ClientOptions rogue;
  rogue.tls.root_ca = pki_.Path("rogue_ca.pem");
  EXPECT_EQ(Make(rogue)->ListObjects().status().code(),
            StatusCode::kUnavailable);
  ClientOptions misnamed = Tls();
  misnamed.tls.server_name_override = "not-mugshot.example";
  EXPECT_EQ(Make(misnamed)->ListObjects().status().code(),
            StatusCode::kUnavailable);
}

TEST_F(AccessTest, MutualTlsNeedsAClientCertificateFromTheCa) {
  ASSERT_NO_FATAL_FAILURE(MakePki());
  std::vector<std::string> flags = TlsFlags();
  flags.insert(flags.end(), {"--tls-ca", pki_.Path("ca.pem")});
  ASSERT_NO_FATAL_FAILURE(StartServer(flags));

  EXPECT_EQ(Make(Tls())->ListObjects().status().code(),
            StatusCode::kUnavailable);
  ClientOptions rogue = Tls();
  rogue.tls.client_cert = pki_.Path("rogue_client.pem");
  rogue.tls.client_key = pki_.Path("rogue_client.key");
  EXPECT_EQ(Make(rogue)->ListObjects().status().code(),
            StatusCode::kUnavailable);

  ClientOptions robot = Tls();
  robot.tls.client_cert = pki_.Path("client.pem");
  robot.tls.client_key = pki_.Path("client.key");
  auto client = Make(robot);
  StatusOr<std::vector<ObjectInfo>> list = client->ListObjects();
  ASSERT_TRUE(list.ok()) << list.status() << server_.log();
  EXPECT_TRUE(list->empty());
  StatusOr<AddViewResult> added =
      client->AddView("can", Cluster(Shape::kCylinder, 1));
  ASSERT_TRUE(added.ok()) << added.status();
  EXPECT_TRUE(added->created);
  EXPECT_TRUE(Contains(server_.log(), "access: mutual TLS")) << server_.log();
}

TEST_F(AccessTest, UnreadableClientTlsFilesFailEveryCall) {
  ClientOptions o;
  o.tls.root_ca = (tmp_.path() / "missing.pem").string();
  StatusOr<std::unique_ptr<Client>> connected =
      Client::Connect("127.0.0.1:1", o);
  EXPECT_EQ(connected.status().code(), StatusCode::kInvalidArgument);
  EXPECT_TRUE(Contains(connected.status().message(), "missing.pem"))
      << connected.status();
  auto client = Client::Create("127.0.0.1:1", o);
  EXPECT_EQ(client->ListObjects().status().code(),
            StatusCode::kInvalidArgument);
  ClientOptions half;
  half.tls.client_cert = "x.pem";
  EXPECT_EQ(Client::Connect("127.0.0.1:1", half).status().code(),
            StatusCode::kInvalidArgument);
}

TEST_F(AccessTest, BadTlsFilesStopTheServer) {
  ASSERT_NO_FATAL_FAILURE(MakePki());
  struct Case {
    std::vector<std::string> flags;
    std::string message;
  };
  const std::vector<Case> cases = {
      {{"--tls-cert", pki_.Path("server.pem")}, "give both or neither"},
      {{"--tls-cert", pki_.Path("server.pem"), "--tls-key",
        pki_.Path("client.key")},
       "does not match the certificate"},
      {{"--tls-cert", pki_.Path("nope.pem"), "--tls-key",
        pki_.Path("server.key")},
       "nope.pem: cannot read"},
      {{"--tls-cert", pki_.Path("server.ext"), "--tls-key",
        pki_.Path("server.key")},
       "no PEM certificate"},
      {{"--tls-cert", pki_.Path("server.pem"), "--tls-key",
        pki_.Path("server.pem")},
       "no unencrypted PEM private key"},
      {{"--tls-ca", pki_.Path("ca.pem")}, "--tls-ca (mutual TLS) needs"},
  };
  for (const Case& c : cases) {
    ProcessResult r = RunServer(c.flags);
    EXPECT_EQ(r.exit_code, 1) << c.message << "\n" << r.err;
    EXPECT_TRUE(Contains(r.err, c.message)) << r.err;
    EXPECT_FALSE(Contains(r.out, "listening")) << r.out;
  }
}

// The warnings of an exposed address. These bind 0.0.0.0 on an ephemeral
// port for a moment (the later --listen wins over ServerProcess's own).
TEST_F(AccessTest, PlaintextOnANonLoopbackAddressWarns) {
  ASSERT_NO_FATAL_FAILURE(StartServer({"--listen", "0.0.0.0:0"}));
  EXPECT_EQ(server_.address().rfind("0.0.0.0:", 0), 0u) << server_.address();
  EXPECT_EQ(server_.Stop(), 0);
  EXPECT_TRUE(Contains(server_.log(),
                       "[warning] serving 0.0.0.0 in plaintext: anyone on the "
                       "network can read the traffic; use --tls-cert"))
      << server_.log();
}

TEST_F(AccessTest, LoopbackDoesNotWarnAndTlsWithoutTokensDoes) {
  ASSERT_NO_FATAL_FAILURE(StartServer({}));
  EXPECT_EQ(server_.Stop(), 0);
  EXPECT_FALSE(Contains(server_.log(), "[warning]")) << server_.log();

  ASSERT_NO_FATAL_FAILURE(MakePki());
  std::vector<std::string> flags = TlsFlags();
  flags.insert(flags.end(), {"--listen", "0.0.0.0:0"});
  ServerProcess exposed;
  ASSERT_TRUE(exposed.Start(tmp_.path() / "exposed.db", flags))
      << exposed.log();
  EXPECT_EQ(exposed.Stop(), 0);
  EXPECT_TRUE(Contains(exposed.log(),
                       "[warning] serving 0.0.0.0 with TLS but no "
                       "--auth-token-file or --tls-ca"))
      << exposed.log();
  EXPECT_FALSE(Contains(exposed.log(), "in plaintext")) << exposed.log();
}

// ---------------------------------------------------------------- tokens

TEST_F(AccessTest, NoOrUnknownTokenIsUnauthenticatedAndChangesNothing) {
  ASSERT_NO_FATAL_FAILURE(StartServer({"--auth-token-file", tokens_}));
  for (const char* token : {"", "not-a-token-we-know-about-0123"}) {
    SCOPED_TRACE(token);
    auto anon = Make(WithToken(token));
    EXPECT_EQ(anon->Classify(Cluster(Shape::kBox, 2)).status().code(),
              StatusCode::kUnauthenticated);
    EXPECT_EQ(
        anon->AddView("can", Cluster(Shape::kCylinder, 1)).status().code(),
        StatusCode::kUnauthenticated);
    EXPECT_EQ(anon->AddViews({{"can", Cluster(Shape::kCylinder, 3), {}}})
                  .status()
                  .code(),
              StatusCode::kUnauthenticated);
    EXPECT_EQ(anon->ListObjects().status().code(),
              StatusCode::kUnauthenticated);
    EXPECT_EQ(anon->GetInfo().status().code(), StatusCode::kUnauthenticated);
    EXPECT_EQ(anon->DeleteObject("can").status().code(),
              StatusCode::kUnauthenticated);
    EXPECT_EQ(anon->DeleteView(1).code(), StatusCode::kUnauthenticated);
    // Probes stay open.
    StatusOr<HealthStatus> h = anon->CheckHealth();
    ASSERT_TRUE(h.ok()) << h.status();
    EXPECT_EQ(*h, HealthStatus::kServing);
  }
  auto writer = Make(WithToken(kWriteToken));
  EXPECT_TRUE(ViewCounts(*writer).empty());
  StatusOr<Info> info = writer->GetInfo();
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_EQ(info->view_count, 0u);
  EXPECT_TRUE(Contains(server_.log(), "AddView peer=")) << server_.log();
  // The server never logs a token.
  EXPECT_FALSE(Contains(server_.log(), "not-a-token-we-know-about"));
}

TEST_F(AccessTest, ReadTokenMayReadButNotWrite) {
  ASSERT_NO_FATAL_FAILURE(StartServer({"--auth-token-file", tokens_}));
  auto writer = Make(WithToken(kWriteToken));
  StatusOr<AddViewResult> can =
      writer->AddView("can", Cluster(Shape::kCylinder, 1));
  ASSERT_TRUE(can.ok()) << can.status() << server_.log();
  ASSERT_TRUE(writer->AddView("box", Cluster(Shape::kBox, 2)).ok());
  const std::map<std::string, uint32_t> before = ViewCounts(*writer);
  ASSERT_EQ(before, (std::map<std::string, uint32_t>{{"box", 1}, {"can", 1}}));

  auto reader = Make(WithToken(kReadToken));
  EXPECT_EQ(ViewCounts(*reader), before);
  EXPECT_TRUE(reader->GetInfo().ok());
  StatusOr<ClassifyResult> cls = reader->Classify(Cluster(Shape::kCylinder, 5));
  ASSERT_TRUE(cls.ok()) << cls.status();
  ASSERT_EQ(cls->objects.size(), 1u);

  EXPECT_EQ(reader->AddView("ball", Cluster(Shape::kSphere, 3)).status().code(),
            StatusCode::kPermissionDenied);
  EXPECT_EQ(reader->AddViews({{"ball", Cluster(Shape::kSphere, 4), {}}})
                .status()
                .code(),
            StatusCode::kPermissionDenied);
  EXPECT_EQ(reader->DeleteObject("can").status().code(),
            StatusCode::kPermissionDenied);
  EXPECT_EQ(reader->DeleteView(can->view_id).code(),
            StatusCode::kPermissionDenied);

  EXPECT_EQ(ViewCounts(*reader), before);
  StatusOr<Info> info = reader->GetInfo();
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_EQ(info->view_count, 2u);
  EXPECT_TRUE(
      Contains(server_.log(), "bearer tokens required (1 read, 1 write)"))
      << server_.log();
}

TEST_F(AccessTest, WriteTokenMayWrite) {
  ASSERT_NO_FATAL_FAILURE(StartServer({"--auth-token-file", tokens_}));
  auto writer = Make(WithToken(kWriteToken));
  StatusOr<AddViewResult> a =
      writer->AddView("can", Cluster(Shape::kCylinder, 1));
  ASSERT_TRUE(a.ok()) << a.status();
  EXPECT_TRUE(a->created);
  StatusOr<BulkResult> bulk =
      writer->AddViews({{"box", Cluster(Shape::kBox, 2), {}}});
  ASSERT_TRUE(bulk.ok()) << bulk.status();
  EXPECT_EQ(bulk->created, 1u);
  EXPECT_TRUE(writer->DeleteView(a->view_id).ok());
  StatusOr<uint32_t> deleted = writer->DeleteObject("box");
  ASSERT_TRUE(deleted.ok()) << deleted.status();
  EXPECT_EQ(*deleted, 1u);
  EXPECT_TRUE(ViewCounts(*writer).empty());
}

// Token rotation without a restart: SIGHUP re-reads the token file. The
// new tokens work and the dropped ones are refused from then on; a file
// that no longer parses keeps the tokens in force (and the server up).
TEST_F(AccessTest, SighupReloadsTheTokenFileAndKeepsItWhenItIsBad) {
  ASSERT_NO_FATAL_FAILURE(StartServer({"--auth-token-file", tokens_}));
  constexpr char kNewWrite[] = "n3w-write-00112233445566778899aabbccdd";
  // Waits until the server logged `line` once more than `before` times.
  auto signal_and_wait = [&](const std::string& line) {
    auto count = [&] {
      const std::string log = server_.log();
      std::size_t n = 0;
      for (auto at = log.find(line); at != std::string::npos;
           at = log.find(line, at + 1)) {
        ++n;
      }
      return n;
    };
    const std::size_t before = count();
    ASSERT_EQ(kill(server_.pid(), SIGHUP), 0);
    const auto deadline =
        std::chrono::steady_clock::now() + std::chrono::seconds(30);
    while (count() == before && std::chrono::steady_clock::now() < deadline) {
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    ASSERT_GT(count(), before) << server_.log();
  };
  auto old_writer = Make(WithToken(kWriteToken));
  auto reader = Make(WithToken(kReadToken));
  auto new_writer = Make(WithToken(kNewWrite));
  ASSERT_TRUE(old_writer->AddView("can", Cluster(Shape::kCylinder, 1)).ok());
  EXPECT_EQ(new_writer->GetInfo().status().code(),
            StatusCode::kUnauthenticated);

  // The write token rotated, the read token kept.
  WriteFile(tokens_, "read " + std::string(kReadToken) + "\nwrite " +
                         std::string(kNewWrite) + "\n");
  ASSERT_NO_FATAL_FAILURE(
      signal_and_wait("SIGHUP: reloaded " + tokens_ + ": 1 read, 1 write"));
  EXPECT_EQ(old_writer->AddView("box", Cluster(Shape::kBox, 2)).status().code(),
            StatusCode::kUnauthenticated);
  ASSERT_TRUE(new_writer->AddView("box", Cluster(Shape::kBox, 2)).ok());
  EXPECT_EQ(ViewCounts(*reader),
            (std::map<std::string, uint32_t>{{"box", 1}, {"can", 1}}));

  // A broken file (a bad line) changes nothing.
  WriteFile(tokens_, "admin " + std::string(kWriteToken) + "\n");
  ASSERT_NO_FATAL_FAILURE(signal_and_wait("SIGHUP: kept the previous tokens"));
  EXPECT_TRUE(new_writer->AddView("ball", Cluster(Shape::kSphere, 3)).ok());
  EXPECT_EQ(old_writer->GetInfo().status().code(),
            StatusCode::kUnauthenticated);
  EXPECT_TRUE(reader->GetInfo().ok());
}

// A replica re-reads --replica-token-file whenever it (re)connects: after
// the writer's read token was rotated (the writer here restarted on the
// same port with the new file, which also breaks the replica's stream), the
// replica follows again with the new token from its updated file.
TEST_F(AccessTest, ReplicaPicksUpARotatedTokenFromItsFileOnReconnect) {
  ASSERT_NO_FATAL_FAILURE(StartServer({"--auth-token-file", tokens_}));
  const int port = server_.port();
  const std::string replica_token = (tmp_.path() / "replica.token").string();
  WriteFile(replica_token, std::string(kReadToken) + "\n");
  ServerProcess replica;
  ASSERT_TRUE(replica.Start(tmp_.path() / "replica.db",
                            {"--replica-of", server_.address(),
                             "--replica-token-file", replica_token}))
      << replica.log();
  ClientOptions plain;
  plain.timeout = std::chrono::milliseconds(20'000);
  auto reader = Client::Create(replica.address(), plain);
  auto wait_for = [&](const std::string& object) {
    std::map<std::string, uint32_t> seen;
    for (int i = 0; i < 300 && seen[object] != 1; ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
      seen = ViewCounts(*reader);
    }
    return seen[object] == 1;
  };
  ASSERT_TRUE(Make(WithToken(kWriteToken))
                  ->AddView("can", Cluster(Shape::kCylinder, 1))
                  .ok());
  ASSERT_TRUE(wait_for("can")) << replica.log();

  constexpr char kNewRead[] = "n3w-read-00112233445566778899aabbccdd";
  WriteFile(tokens_, "read " + std::string(kNewRead) + "\nwrite " +
                         std::string(kWriteToken) + "\n");
  WriteFile(replica_token, std::string(kNewRead) + "\n");
  ASSERT_EQ(server_.Stop(), 0) << server_.log();
  ASSERT_NO_FATAL_FAILURE(StartServer({"--auth-token-file", tokens_, "--listen",
                                       "127.0.0.1:" + std::to_string(port)}));
  ASSERT_EQ(server_.port(), port);
  ASSERT_TRUE(Make(WithToken(kWriteToken))
                  ->AddView("box", Cluster(Shape::kBox, 2))
                  .ok());
  EXPECT_TRUE(wait_for("box")) << replica.log();
  EXPECT_TRUE(Contains(replica.log(), "replica: using the new token in"))
      << replica.log();
  EXPECT_EQ(replica.Stop(), 0) << replica.log();
}

// Without --auth-token-file SIGHUP only logs: nothing to reload, nothing
// changes, the server stays up.
TEST_F(AccessTest, SighupWithoutATokenFileChangesNothing) {
  ASSERT_NO_FATAL_FAILURE(StartServer({}));
  ASSERT_EQ(kill(server_.pid(), SIGHUP), 0);
  const auto deadline =
      std::chrono::steady_clock::now() + std::chrono::seconds(30);
  while (!Contains(server_.log(), "SIGHUP: no --auth-token-file") &&
         std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_TRUE(Contains(server_.log(), "SIGHUP: no --auth-token-file"))
      << server_.log();
  auto anyone = Make({});
  EXPECT_TRUE(anyone->AddView("can", Cluster(Shape::kCylinder, 1)).ok());
}

TEST_F(AccessTest, TokenIsSentOnAnInjectedChannel) {
  ASSERT_NO_FATAL_FAILURE(StartServer({"--auth-token-file", tokens_}));
  auto channel = grpc::CreateChannel(server_.address(),
                                     grpc::InsecureChannelCredentials());
  Client with(channel, WithToken(kReadToken));
  EXPECT_TRUE(with.ListObjects().ok());
  Client without(channel, {});
  EXPECT_EQ(without.ListObjects().status().code(),
            StatusCode::kUnauthenticated);
}

TEST_F(AccessTest, TokensOverMutualTls) {
  ASSERT_NO_FATAL_FAILURE(MakePki());
  std::vector<std::string> flags = TlsFlags();
  flags.insert(flags.end(),
               {"--tls-ca", pki_.Path("ca.pem"), "--auth-token-file", tokens_});
  ASSERT_NO_FATAL_FAILURE(StartServer(flags));
  ClientOptions robot = Tls();
  robot.tls.client_cert = pki_.Path("client.pem");
  robot.tls.client_key = pki_.Path("client.key");
  EXPECT_EQ(Make(robot)->ListObjects().status().code(),
            StatusCode::kUnauthenticated);
  auto reader = Make(WithToken(kReadToken, robot));
  EXPECT_TRUE(reader->ListObjects().ok());
  EXPECT_EQ(
      reader->AddView("can", Cluster(Shape::kCylinder, 1)).status().code(),
      StatusCode::kPermissionDenied);
  EXPECT_TRUE(Make(WithToken(kWriteToken, robot))
                  ->AddView("can", Cluster(Shape::kCylinder, 1))
                  .ok());
}

// A read replica follows a writer that runs mutual TLS and tokens: it
// verifies the writer with --replica-tls-ca, presents the client
// certificate, and sends a read token (--replica-token-file).
TEST_F(AccessTest, ReplicaFollowsAWriterOverMutualTlsWithAReadToken) {
  ASSERT_NO_FATAL_FAILURE(MakePki());
  std::vector<std::string> flags = TlsFlags();
  flags.insert(flags.end(),
               {"--tls-ca", pki_.Path("ca.pem"), "--auth-token-file", tokens_});
  ASSERT_NO_FATAL_FAILURE(StartServer(flags));
  const std::string replica_token = (tmp_.path() / "replica.token").string();
  WriteFile(replica_token, std::string(kReadToken) + "\n");
  ServerProcess replica;
  ASSERT_TRUE(replica.Start(
      tmp_.path() / "replica.db",
      {"--replica-of", server_.address(), "--replica-tls-ca",
       pki_.Path("ca.pem"), "--replica-tls-cert", pki_.Path("client.pem"),
       "--replica-tls-key", pki_.Path("client.key"), "--replica-token-file",
       replica_token}))
      << replica.log();

  ClientOptions writer_opts = Tls();
  writer_opts.tls.client_cert = pki_.Path("client.pem");
  writer_opts.tls.client_key = pki_.Path("client.key");
  ASSERT_TRUE(Make(WithToken(kWriteToken, writer_opts))
                  ->AddView("can", Cluster(Shape::kCylinder, 1))
                  .ok());
  ClientOptions plain;
  plain.timeout = std::chrono::milliseconds(20'000);
  auto reader = Client::Create(replica.address(), plain);
  std::map<std::string, uint32_t> seen;
  for (int i = 0; i < 100 && seen["can"] != 1; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    seen = ViewCounts(*reader);
  }
  EXPECT_EQ(seen["can"], 1u) << replica.log();
  EXPECT_EQ(replica.Stop(), 0) << replica.log();
}

TEST_F(AccessTest, BadTokenFilesStopTheServer) {
  const std::string good(kReadToken);
  struct Case {
    std::string text;
    std::string message;  // after "FILE"
  };
  const std::vector<Case> cases = {
      {"", ": no tokens"},
      {"# only a comment\n\n", ": no tokens"},
      {"read " + good + "\nadmin " + std::string(kWriteToken) + "\n",
       ":2: expected `read <token>` or `write <token>`, got role 'admin'"},
      {"\n\nwrite\n", ":3: role 'write' has no token"},
      {"read short\n", ":1: token is 5 characters; 16 to 512 are allowed"},
      {"read " + good + "\nwrite " + good + "\n", ":2: token appears twice"},
      {"read " + good + " extra\n", ":1: more than one token on the line"},
      {"read " + good + "\xc3\xa9\n", ":1: token holds a character"},
  };
  for (size_t i = 0; i < cases.size(); ++i) {
    const std::string file =
        (tmp_.path() / ("bad" + std::to_string(i))).string();
    WriteFile(file, cases[i].text);
    ProcessResult r = RunServer({"--auth-token-file", file});
    EXPECT_EQ(r.exit_code, 1) << i << ": " << r.err;
    EXPECT_TRUE(Contains(r.err, file + cases[i].message))
        << i << ": want '" << file + cases[i].message << "' in\n"
        << r.err;
    EXPECT_FALSE(Contains(r.out, "listening")) << r.out;
  }
  ProcessResult missing =
      RunServer({"--auth-token-file", (tmp_.path() / "nope").string()});
  EXPECT_EQ(missing.exit_code, 1);
  EXPECT_TRUE(Contains(missing.err, "cannot read token file")) << missing.err;
}

// ------------------------------------------------------------------- CLI

TEST_F(AccessTest, CliSendsTheTokenFromFileOrEnvironment) {
  ASSERT_TRUE(fs::exists(CliPath())) << CliPath() << " not built";
  ASSERT_NO_FATAL_FAILURE(StartServer({"--auth-token-file", tokens_}));
  const std::string write_file = (tmp_.path() / "write.tok").string();
  const std::string read_file = (tmp_.path() / "read.tok").string();
  WriteFile(write_file, std::string(kWriteToken) + "\n");
  WriteFile(read_file, std::string(kReadToken) + "\n");
  const fs::path pcd = tmp_.path() / "can.pcd";
  ASSERT_TRUE(::mugshot::testing::WriteBinaryPcd(
      pcd.string(), SyntheticView(Shape::kCylinder, 1)));
  const auto cli = [&](std::vector<std::string> args,
                       std::optional<std::string> env_token = std::nullopt) {
    std::vector<std::string> argv = {CliPath().string(), "--server",
                                     server_.address()};
    argv.insert(argv.end(), args.begin(), args.end());
    return RunProcess(
        argv, {{"MUGSHOT_SERVER", std::nullopt}, {"MUGSHOT_TOKEN", env_token}});
  };

  ProcessResult none = cli({"list"});
  EXPECT_EQ(none.exit_code, 1) << none.err;
  EXPECT_TRUE(Contains(none.err, "UNAUTHENTICATED")) << none.err;

  ProcessResult add = cli({"--token-file", write_file, "add-view", "--object",
                           "can", pcd.string()});
  EXPECT_EQ(add.exit_code, 0) << add.err;
  ProcessResult denied = cli({"delete", "can", "--token-file", read_file});
  EXPECT_EQ(denied.exit_code, 1) << denied.err;
  EXPECT_TRUE(Contains(denied.err, "PERMISSION_DENIED")) << denied.err;

  ProcessResult list = cli({"list", "--json"}, std::string(kReadToken));
  EXPECT_EQ(list.exit_code, 0) << list.err;
  EXPECT_TRUE(Contains(list.out, "\"can\"")) << list.out;

  ProcessResult missing = cli({"--token-file", read_file + ".nope", "list"});
  EXPECT_EQ(missing.exit_code, 2) << missing.err;
  EXPECT_TRUE(Contains(missing.err, "--token-file")) << missing.err;
}

TEST_F(AccessTest, CliTalksTls) {
  ASSERT_TRUE(fs::exists(CliPath())) << CliPath() << " not built";
  ASSERT_NO_FATAL_FAILURE(MakePki());
  std::vector<std::string> flags = TlsFlags();
  flags.insert(flags.end(), {"--tls-ca", pki_.Path("ca.pem")});
  ASSERT_NO_FATAL_FAILURE(StartServer(flags));
  const auto cli = [&](std::vector<std::string> args) {
    std::vector<std::string> argv = {CliPath().string(), "--server",
                                     server_.address()};
    argv.insert(argv.end(), args.begin(), args.end());
    return RunProcess(argv, {{"MUGSHOT_SERVER", std::nullopt},
                             {"MUGSHOT_TOKEN", std::nullopt}});
  };
  ProcessResult ok = cli({"--tls-ca", pki_.Path("ca.pem"), "--tls-cert",
                          pki_.Path("client.pem"), "--tls-key",
                          pki_.Path("client.key"), "health"});
  EXPECT_EQ(ok.exit_code, 0) << ok.err;
  EXPECT_EQ(ok.out, "SERVING\n");
  ProcessResult no_cert = cli({"--tls-ca", pki_.Path("ca.pem"), "list"});
  EXPECT_EQ(no_cert.exit_code, 1) << no_cert.err;
  EXPECT_TRUE(Contains(no_cert.err, "UNAVAILABLE")) << no_cert.err;
  ProcessResult half = cli({"--tls-cert", pki_.Path("client.pem"), "list"});
  EXPECT_EQ(half.exit_code, 2) << half.err;
}

}  // namespace
}  // namespace mugshot::client
