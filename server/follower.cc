#include "follower.h"

#include <grpcpp/support/channel_arguments.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cctype>
#include <fstream>
#include <iterator>
#include <memory>
#include <optional>
#include <utility>

#include "mugshot/v1/mugshot.grpc.pb.h"
#include "replication.h"
#include "service.h"
#include "text.h"

namespace mugshot::server {
namespace {

using Clock = std::chrono::steady_clock;

int64_t NowMs() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             Clock::now().time_since_epoch())
      .count();
}

Status FromGrpc(const grpc::Status& s) {
  if (s.ok()) return OkStatus();
  return Status(static_cast<StatusCode>(s.error_code()), s.error_message());
}

}  // namespace

Follower::Follower(db::Database* db, ModelSet* models, std::mutex* write_mu,
                   Options options)
    : db_(db),
      models_(models),
      write_mu_(write_mu),
      options_(std::move(options)),
      token_(options_.token) {}

Follower::~Follower() { Stop(); }

Status Follower::Start() {
  MUGSHOT_ASSIGN_OR_RETURN(int64_t seq, db_->LatestSeq());
  applied_seq_ = seq;
  thread_ = std::thread([this] { Run(); });
  watchdog_ = std::thread([this] { Watchdog(); });
  return OkStatus();
}

void Follower::Stop() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stopping_ = true;
    if (call_ != nullptr) call_->TryCancel();
    cv_.notify_all();
  }
  if (thread_.joinable()) thread_.join();
  if (watchdog_.joinable()) watchdog_.join();
}

bool Follower::SleepFor(std::chrono::milliseconds d) {
  std::unique_lock<std::mutex> lock(mu_);
  return !cv_.wait_for(lock, d, [this] { return stopping_; });
}

void Follower::Watchdog() {
  std::unique_lock<std::mutex> lock(mu_);
  while (!cv_.wait_for(lock, std::chrono::seconds(1),
                       [this] { return stopping_; })) {
    const int64_t last = last_contact_ms_.load();
    if (call_ != nullptr && connected_ && last > 0 &&
        NowMs() - last > options_.stall_timeout.count()) {
      spdlog::warn("replica: no message from {} for {} ms; reconnecting",
                   options_.writer, NowMs() - last);
      call_->TryCancel();
    }
  }
}

void Follower::Run() {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(static_cast<int>(options_.max_message_bytes));
  // Reconnect attempts are paced by our own backoff, not gRPC's (which
  // could otherwise wait up to two minutes after the writer comes back).
  args.SetInt(GRPC_ARG_INITIAL_RECONNECT_BACKOFF_MS, 100);
  args.SetInt(GRPC_ARG_MAX_RECONNECT_BACKOFF_MS, 1000);
  auto channel = grpc::CreateCustomChannel(
      options_.writer,
      options_.credentials ? options_.credentials
                           : grpc::InsecureChannelCredentials(),
      args);
  auto stub = v1::Mugshot::NewStub(channel);
  const std::chrono::milliseconds initial_backoff(100);
  std::chrono::milliseconds backoff = initial_backoff;
  spdlog::info("replica: following {} from seq {}", options_.writer,
               applied_seq_.load());
  for (;;) {
    bool made_contact = false;
    Status s = FollowOnce(*stub, &made_contact);
    {
      std::lock_guard<std::mutex> lock(mu_);
      connected_ = false;
      if (stopping_) return;
      last_error_ = s.ToString();
    }
    if (made_contact) backoff = initial_backoff;
    if (s.code() == StatusCode::kFailedPrecondition) {
      spdlog::error("replica: refusing to follow {}: {}", options_.writer,
                    s.ToString());
      backoff = options_.max_backoff;
    } else {
      spdlog::warn("replica: stream from {} ended: {}; retrying in {} ms",
                   options_.writer, s.ToString(), backoff.count());
    }
    if (!SleepFor(backoff)) return;
    backoff = std::min(backoff * 2, options_.max_backoff);
  }
}

Status Follower::FollowOnce(v1::Mugshot::Stub& stub, bool* made_contact) {
  grpc::ClientContext ctx;
  if (!options_.token_file.empty()) {
    auto token = ReadReplicaToken(options_.token_file);
    if (token.ok()) {
      if (*token != token_) {
        spdlog::info("replica: using the new token in {}", options_.token_file);
      }
      token_ = std::move(token).value();
    } else {
      spdlog::warn("replica: kept the previous token: {}",
                   token.status().message());
    }
  }
  if (!token_.empty()) {
    ctx.AddMetadata("authorization", "Bearer " + token_);
  }
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (stopping_) return UnavailableError("stopping");
    call_ = &ctx;
  }
  // Unregister the context on every way out, under the lock, so Stop and
  // the watchdog never cancel a dead one.
  struct Unregister {
    Follower* f;
    ~Unregister() {
      std::lock_guard<std::mutex> lock(f->mu_);
      f->call_ = nullptr;
    }
  } unregister{this};

  v1::WatchViewsRequest req;
  req.set_after_seq(static_cast<uint64_t>(applied_seq_.load()));
  req.set_descriptor_settings(options_.descriptor_settings);
  std::unique_ptr<grpc::ClientReader<v1::ViewChange>> reader =
      stub.WatchViews(&ctx, req);
  v1::ViewChange msg;
  Status failure;
  while (reader->Read(&msg)) {
    last_contact_ms_ = NowMs();
    if (msg.has_heartbeat()) {
      Status s = CheckIdentity(msg.heartbeat());
      if (!s.ok()) {
        failure = s;
        break;
      }
      writer_seq_ = static_cast<int64_t>(msg.heartbeat().latest_seq());
      if (!*made_contact) {
        *made_contact = true;
        std::lock_guard<std::mutex> lock(mu_);
        connected_ = true;
        last_error_.clear();
        spdlog::info("replica: connected to {} (writer seq {}, applied {})",
                     options_.writer, writer_seq_.load(), applied_seq_.load());
      }
      continue;
    }
    Status s = Apply(msg);
    if (!s.ok()) {
      failure = s;
      break;
    }
  }
  if (!failure.ok()) {
    ctx.TryCancel();
    (void)reader->Finish();
    return failure;
  }
  Status s = FromGrpc(reader->Finish());
  if (s.ok()) return UnavailableError("writer ended the stream");
  return s;
}

Status Follower::CheckIdentity(const v1::Heartbeat& hb) {
  if (hb.descriptor_settings() != options_.descriptor_settings) {
    return FailedPreconditionError(
        "descriptor settings differ: writer " + hb.descriptor_settings() +
        ", this replica " + options_.descriptor_settings +
        "; run both with the same settings");
  }
  if (identity_checked_) return OkStatus();
  if (hb.database_id().empty()) {
    return FailedPreconditionError("the writer sent no database id");
  }
  MUGSHOT_ASSIGN_OR_RETURN(std::optional<std::string> local,
                           db_->GetSetting(kDatabaseIdKey));
  if (local.has_value() && *local != hb.database_id()) {
    return FailedPreconditionError(
        "local database " + db_->path() + " is a copy of database " + *local +
        ", but " + options_.writer + " serves database " + hb.database_id() +
        "; start this replica with an empty --db");
  }
  if (!local.has_value()) {
    MUGSHOT_ASSIGN_OR_RETURN(int64_t views, db_->ViewCount());
    MUGSHOT_ASSIGN_OR_RETURN(int64_t seq, db_->LatestSeq());
    if (views > 0 || seq > 0) {
      return FailedPreconditionError(
          "local database " + db_->path() + " holds " + std::to_string(views) +
          " views that were not replicated from " + options_.writer +
          "; start this replica with an empty --db");
    }
    MUGSHOT_RETURN_IF_ERROR(db_->PutSetting(kDatabaseIdKey, hb.database_id()));
  }
  identity_checked_ = true;
  return OkStatus();
}

Status Follower::Apply(const v1::ViewChange& msg) {
  MUGSHOT_ASSIGN_OR_RETURN(db::Change change, ChangeFromProto(msg));
  {
    std::lock_guard<std::mutex> lock(*write_mu_);
    MUGSHOT_ASSIGN_OR_RETURN(bool applied, db_->ApplyChange(change));
    if (applied) {
      if (change.kind == db::Change::Kind::kDeleteView) {
        // Absent when its add was superseded: nothing to remove.
        (void)models_->RemoveView(change.view_id);
      } else if (change.view.has_value()) {
        Status s = models_->Add(
            {change.view_id, change.object, change.view->descriptor});
        if (s.code() == StatusCode::kInvalidArgument) {
          // Stored as the writer stored it, so the logs stay in step; a
          // restart skips it the same way (LoadModels).
          spdlog::error(
              "replica: view {} of \"{}\" is stored but cannot be indexed "
              "and is NOT served: {}",
              change.view_id, Printable(change.object), s.message());
        } else if (!s.ok()) {
          return InternalError(
              "replicated view " + std::to_string(change.view_id) +
              " is stored but could not be indexed: " + s.ToString());
        }
      }
    }
  }
  applied_seq_ = std::max(applied_seq_.load(), change.seq);
  writer_seq_ = std::max(writer_seq_.load(), change.seq);
  if (options_.on_applied) options_.on_applied();
  return OkStatus();
}

void Follower::FillStatus(v1::ReplicaStatus* out) const {
  out->set_writer(options_.writer);
  {
    std::lock_guard<std::mutex> lock(mu_);
    out->set_connected(connected_);
    out->set_last_error(last_error_);
  }
  const int64_t applied = applied_seq_.load();
  const int64_t writer = writer_seq_.load();
  out->set_applied_seq(static_cast<uint64_t>(applied));
  out->set_writer_seq(static_cast<uint64_t>(writer));
  out->set_lag_changes(
      static_cast<uint64_t>(std::max<int64_t>(0, writer - applied)));
  const int64_t last = last_contact_ms_.load();
  out->set_last_contact_ms_ago(
      last > 0 ? static_cast<uint64_t>(std::max<int64_t>(0, NowMs() - last))
               : 0);
}

Replication::Replication() = default;

Replication::~Replication() {
  BeginShutdown();
  if (hub) hub->Join();
}

void Replication::StartFollowing() {
  if (!follower) return;
  Status s = follower->Start();
  if (!s.ok())
    spdlog::error("replica: cannot start following: {}", s.ToString());
}

void Replication::BeginShutdown() {
  if (follower) follower->Stop();
  if (hub) hub->BeginShutdown();
}

namespace {

StatusOr<std::string> ReadPemFile(const char* flag, const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::string text((std::istreambuf_iterator<char>(in)),
                   std::istreambuf_iterator<char>());
  if (!in.good() && !in.eof()) text.clear();
  if (text.find("-----BEGIN") == std::string::npos) {
    return InvalidArgumentError(std::string(flag) + " " + path +
                                " is unreadable or not a PEM file");
  }
  return text;
}

StatusOr<std::shared_ptr<grpc::ChannelCredentials>> ReplicaCredentials(
    const ReplicaTls& tls) {
  if (tls.cert.empty() != tls.key.empty()) {
    return InvalidArgumentError(
        "--replica-tls-cert and --replica-tls-key go together");
  }
  grpc::SslCredentialsOptions ssl;
  if (!tls.ca.empty()) {
    MUGSHOT_ASSIGN_OR_RETURN(ssl.pem_root_certs,
                             ReadPemFile("--replica-tls-ca", tls.ca));
  }
  if (!tls.cert.empty()) {
    MUGSHOT_ASSIGN_OR_RETURN(ssl.pem_cert_chain,
                             ReadPemFile("--replica-tls-cert", tls.cert));
    MUGSHOT_ASSIGN_OR_RETURN(ssl.pem_private_key,
                             ReadPemFile("--replica-tls-key", tls.key));
  }
  return grpc::SslCredentials(ssl);
}

}  // namespace

StatusOr<std::string> ReadReplicaToken(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  while (in && std::getline(in, line)) {
    while (!line.empty() &&
           std::isspace(static_cast<unsigned char>(line.back()))) {
      line.pop_back();
    }
    if (!line.empty()) break;
  }
  if (line.empty()) {
    return InvalidArgumentError("--replica-token-file " + path +
                                " is unreadable or holds no token");
  }
  return line;
}

StatusOr<std::unique_ptr<Replication>> SetUpReplication(
    db::Database* db, ModelSet* models, MugshotService* service,
    const std::string& descriptor_settings, uint64_t max_message_bytes,
    const std::string& replica_of, const std::string& replica_token_file,
    const ReplicaTls& replica_tls) {
  auto r = std::make_unique<Replication>();
  std::string database_id;
  if (replica_of.empty()) {
    MUGSHOT_ASSIGN_OR_RETURN(database_id, EnsureDatabaseId(*db));
  } else {
    // Adopted from the writer on first contact (Follower::CheckIdentity).
    MUGSHOT_ASSIGN_OR_RETURN(std::optional<std::string> id,
                             db->GetSetting(kDatabaseIdKey));
    database_id = id.value_or("");
  }
  r->hub =
      std::make_unique<ReplicationHub>(db, descriptor_settings, database_id);
  std::function<void(v1::ReplicaStatus*)> status;
  if (!replica_of.empty()) {
    Follower::Options options;
    options.writer = replica_of;
    options.descriptor_settings = descriptor_settings;
    options.max_message_bytes = max_message_bytes;
    if (!replica_token_file.empty()) {
      MUGSHOT_ASSIGN_OR_RETURN(options.token,
                               ReadReplicaToken(replica_token_file));
      options.token_file = replica_token_file;
    }
    if (replica_tls.enabled()) {
      MUGSHOT_ASSIGN_OR_RETURN(options.credentials,
                               ReplicaCredentials(replica_tls));
    }
    ReplicationHub* hub = r->hub.get();
    options.on_applied = [hub] { hub->Notify(); };
    r->follower = std::make_unique<Follower>(
        db, models, &service->write_mutex(), std::move(options));
    Follower* f = r->follower.get();
    status = [f](v1::ReplicaStatus* out) { f->FillStatus(out); };
  }
  service->SetReplication(r->hub.get(), std::move(status));
  return r;
}

}  // namespace mugshot::server
