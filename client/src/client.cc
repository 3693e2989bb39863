#include "mugshot/client/client.h"

#include <grpcpp/create_channel.h>
#include <grpcpp/generic/generic_stub.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/support/byte_buffer.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <future>
#include <sstream>
#include <utility>

#include "health_codec.h"
#include "mugshot/v1/mugshot.grpc.pb.h"
#include "mugshot/wire/address.h"

namespace mugshot::client {
namespace {

namespace pb = ::mugshot::v1;

Status FromGrpc(const grpc::Status& s) {
  if (s.ok()) return OkStatus();
  // grpc::StatusCode and mugshot::StatusCode share abseil's numbering.
  return Status(static_cast<StatusCode>(s.error_code()), s.error_message());
}

pb::DepthEncoding ToProto(DepthEncoding e) {
  return e == DepthEncoding::kZstd ? pb::DEPTH_ENCODING_ZSTD
                                   : pb::DEPTH_ENCODING_RVL;
}
wire::DepthCodec ToWire(DepthEncoding e) {
  return e == DepthEncoding::kZstd ? wire::DepthCodec::kZstd
                                   : wire::DepthCodec::kRvl;
}
pb::ColorEncoding ToProto(ColorEncoding e) {
  switch (e) {
    case ColorEncoding::kNone: return pb::COLOR_ENCODING_NONE;
    case ColorEncoding::kJpeg: return pb::COLOR_ENCODING_JPEG;
    case ColorEncoding::kPng: return pb::COLOR_ENCODING_PNG;
    case ColorEncoding::kZstd: return pb::COLOR_ENCODING_ZSTD;
  }
  return pb::COLOR_ENCODING_NONE;
}
wire::ColorCodec ToWire(ColorEncoding e) {
  switch (e) {
    case ColorEncoding::kNone: return wire::ColorCodec::kNone;
    case ColorEncoding::kJpeg: return wire::ColorCodec::kJpeg;
    case ColorEncoding::kPng: return wire::ColorCodec::kPng;
    case ColorEncoding::kZstd: return wire::ColorCodec::kZstd;
  }
  return wire::ColorCodec::kNone;
}

Status EncodeFrame(const RgbdInput& in, pb::RgbdFrame* out) {
  const wire::DepthImage& d = in.depth;
  if (d.width == 0 || d.height == 0 ||
      d.data.size() != static_cast<size_t>(d.width) * d.height) {
    return InvalidArgumentError("depth image is empty or its size (" +
                                std::to_string(d.data.size()) +
                                ") is not width * height");
  }
  if (!(in.depth_unit_m > 0.0f)) {
    return InvalidArgumentError("depth_unit_m must be > 0");
  }
  const bool has_color = in.color.width != 0 && in.color_encoding !=
                                                    ColorEncoding::kNone;
  if (has_color &&
      (in.color.width != d.width || in.color.height != d.height)) {
    return InvalidArgumentError("colour image is " +
                                std::to_string(in.color.width) + "x" +
                                std::to_string(in.color.height) +
                                " but depth is " + std::to_string(d.width) +
                                "x" + std::to_string(d.height));
  }
  MUGSHOT_ASSIGN_OR_RETURN(std::string depth_bytes,
                           wire::EncodeDepth(d, ToWire(in.depth_encoding)));
  out->set_width(d.width);
  out->set_height(d.height);
  out->set_fx(in.intrinsics.fx);
  out->set_fy(in.intrinsics.fy);
  out->set_cx(in.intrinsics.cx);
  out->set_cy(in.intrinsics.cy);
  out->set_depth_unit_m(in.depth_unit_m);
  out->set_depth_encoding(ToProto(in.depth_encoding));
  out->set_depth(std::move(depth_bytes));
  if (has_color) {
    MUGSHOT_ASSIGN_OR_RETURN(
        std::string color_bytes,
        wire::EncodeColor(in.color, ToWire(in.color_encoding),
                          in.jpeg_quality));
    out->set_color_encoding(ToProto(in.color_encoding));
    out->set_color(std::move(color_bytes));
  } else {
    out->set_color_encoding(pb::COLOR_ENCODING_NONE);
  }
  return OkStatus();
}

Status EncodeCluster(const ClusterInput& in, pb::PackedCluster* out) {
  const size_t n = in.points.size();
  if (n == 0) return InvalidArgumentError("cluster has no points");
  if (in.points.xyz.size() != 3 * n || in.points.rgb.size() != 3 * n) {
    return InvalidArgumentError("cluster xyz/rgb sizes differ");
  }
  if (!(in.quantum_m > 0.0f)) {
    return InvalidArgumentError("quantum_m must be > 0");
  }
  MUGSHOT_ASSIGN_OR_RETURN(std::string data,
                           wire::EncodeCluster(in.points, in.quantum_m));
  out->set_point_count(static_cast<uint32_t>(n));
  out->set_quantum_m(in.quantum_m);
  out->set_data(std::move(data));
  if (in.plane) {
    for (float v : *in.plane) out->add_plane(v);
  }
  return OkStatus();
}

Status EncodeCloud(const CloudInput& in, pb::Cloud* out) {
  switch (in.kind) {
    case CloudKind::kAuto: out->set_kind(pb::Cloud::KIND_AUTO); break;
    case CloudKind::kScene: out->set_kind(pb::Cloud::KIND_SCENE); break;
    case CloudKind::kCluster: out->set_kind(pb::Cloud::KIND_CLUSTER); break;
  }
  if (const auto* frame = std::get_if<RgbdInput>(&in.data)) {
    return EncodeFrame(*frame, out->mutable_frame());
  }
  return EncodeCluster(std::get<ClusterInput>(in.data),
                       out->mutable_cluster());
}

Vec3 FromProto(const pb::Vec3& v) { return {v.x(), v.y(), v.z()}; }

Geometry FromProto(const pb::Geometry& g) {
  return {g.height_m(), g.major_m(), g.minor_m(), g.plane_known()};
}

std::optional<std::array<float, 4>> PlaneFromProto(
    const google::protobuf::RepeatedField<float>& p) {
  if (p.size() != 4) return std::nullopt;
  return std::array<float, 4>{p[0], p[1], p[2], p[3]};
}

ObjectResult FromProto(const pb::ObjectResult& o) {
  ObjectResult r;
  r.label = o.label();
  r.confidence = o.confidence();
  r.best_label = o.best_label();
  r.unknown_reason = o.unknown_reason();
  r.points = o.point_count();
  r.geometry = FromProto(o.geometry());
  r.boxes.camera.min = FromProto(o.camera_min());
  r.boxes.camera.max = FromProto(o.camera_max());
  r.boxes.plane.base_center = FromProto(o.plane_base_center());
  r.boxes.plane.yaw_rad = o.plane_yaw_rad();
  r.boxes.plane.extents = FromProto(o.plane_extents());
  r.candidates.reserve(o.candidates_size());
  for (const pb::Candidate& c : o.candidates()) {
    r.candidates.push_back({c.view_id(), c.object(), c.vfh_distance(),
                            c.height_diff_mm(), c.major_diff_mm(),
                            c.minor_diff_mm(), c.geometry_distance(),
                            c.color_distance(), c.score()});
  }
  r.indices.assign(o.indices().begin(), o.indices().end());
  return r;
}

pb::Metric ToProto(Metric m) {
  switch (m) {
    case Metric::kDefault: return pb::METRIC_UNSPECIFIED;
    case Metric::kL1: return pb::METRIC_L1;
    case Metric::kL2: return pb::METRIC_L2;
    case Metric::kBhattacharyya: return pb::METRIC_BHATTACHARYYA;
    case Metric::kKL: return pb::METRIC_KL;
    case Metric::kChi2: return pb::METRIC_CHI2;
    case Metric::kHIK: return pb::METRIC_HIK;
  }
  return pb::METRIC_UNSPECIFIED;
}

pb::Stages ToProto(Stages s) {
  switch (s) {
    case Stages::kDefault: return pb::STAGES_UNSPECIFIED;
    case Stages::kVfh: return pb::STAGES_VFH;
    case Stages::kVfhGeometry: return pb::STAGES_VFH_GEOMETRY;
    case Stages::kVfhGeometryColor: return pb::STAGES_VFH_GEOMETRY_COLOR;
  }
  return pb::STAGES_UNSPECIFIED;
}

// A PEM field of TlsOptions: the PEM text, or a file holding it.
StatusOr<std::string> LoadPem(const char* what, const std::string& value) {
  if (value.find("-----BEGIN") != std::string::npos) return value;
  std::ifstream in(value, std::ios::binary);
  if (!in) {
    return InvalidArgumentError(std::string("TLS ") + what + " " + value +
                                ": cannot read: " + std::strerror(errno));
  }
  std::ostringstream text;
  text << in.rdbuf();
  if (text.str().find("-----BEGIN") == std::string::npos) {
    return InvalidArgumentError(std::string("TLS ") + what + " " + value +
                                ": not a PEM file");
  }
  return text.str();
}

StatusOr<std::shared_ptr<grpc::ChannelCredentials>> TlsCredentials(
    const TlsOptions& tls) {
  if (tls.client_cert.empty() != tls.client_key.empty()) {
    return InvalidArgumentError(
        "TLS client certificate and key go together: set both or neither");
  }
  grpc::SslCredentialsOptions ssl;
  if (!tls.root_ca.empty()) {
    MUGSHOT_ASSIGN_OR_RETURN(ssl.pem_root_certs, LoadPem("CA", tls.root_ca));
  }
  if (!tls.client_cert.empty()) {
    MUGSHOT_ASSIGN_OR_RETURN(ssl.pem_cert_chain,
                             LoadPem("client certificate", tls.client_cert));
    MUGSHOT_ASSIGN_OR_RETURN(ssl.pem_private_key,
                             LoadPem("client key", tls.client_key));
  }
  return grpc::SslCredentials(ssl);
}

std::chrono::system_clock::time_point FromProto(
    const google::protobuf::Timestamp& t) {
  return std::chrono::system_clock::time_point(
      std::chrono::duration_cast<std::chrono::system_clock::duration>(
          std::chrono::seconds(t.seconds()) +
          std::chrono::nanoseconds(t.nanos())));
}

}  // namespace

std::optional<Metric> ParseMetric(const std::string& name) {
  if (name == "l1") return Metric::kL1;
  if (name == "l2") return Metric::kL2;
  if (name == "bhattacharyya") return Metric::kBhattacharyya;
  if (name == "kl") return Metric::kKL;
  if (name == "chi2") return Metric::kChi2;
  if (name == "hik") return Metric::kHIK;
  return std::nullopt;
}

std::optional<Stages> ParseStages(const std::string& name) {
  if (name == "vfh") return Stages::kVfh;
  if (name == "vfh+geometry") return Stages::kVfhGeometry;
  if (name == "vfh+geometry+color") return Stages::kVfhGeometryColor;
  return std::nullopt;
}

std::optional<DepthEncoding> ParseDepthEncoding(const std::string& name) {
  if (name == "rvl") return DepthEncoding::kRvl;
  if (name == "zstd") return DepthEncoding::kZstd;
  return std::nullopt;
}

std::optional<ColorEncoding> ParseColorEncoding(const std::string& name) {
  if (name == "none") return ColorEncoding::kNone;
  if (name == "jpeg") return ColorEncoding::kJpeg;
  if (name == "png") return ColorEncoding::kPng;
  if (name == "zstd") return ColorEncoding::kZstd;
  return std::nullopt;
}

const char* HealthStatusName(HealthStatus s) {
  switch (s) {
    case HealthStatus::kUnknown: return "UNKNOWN";
    case HealthStatus::kServing: return "SERVING";
    case HealthStatus::kNotServing: return "NOT_SERVING";
    case HealthStatus::kServiceUnknown: return "SERVICE_UNKNOWN";
  }
  return "UNKNOWN";
}

struct Client::Impl {
  Impl(std::shared_ptr<grpc::ChannelInterface> ch, ClientOptions opts)
      : channel(std::move(ch)),
        stub(pb::Mugshot::NewStub(channel)),
        generic(channel),
        options(opts) {}

  // Every call gets a deadline; wait_for_ready stays false so a down server
  // fails at once with UNAVAILABLE instead of hanging until the deadline.
  // The token is plain metadata rather than grpc::CallCredentials, which
  // gRPC would refuse to send over a plaintext channel (loopback use).
  Status Prepare(grpc::ClientContext* ctx, const CallOptions& call) const {
    MUGSHOT_RETURN_IF_ERROR(init_error);
    const std::chrono::milliseconds t = call.timeout.value_or(options.timeout);
    ctx->set_deadline(std::chrono::system_clock::now() + t);
    if (!options.bearer_token.empty()) {
      ctx->AddMetadata("authorization", "Bearer " + options.bearer_token);
    }
    return OkStatus();
  }

  // Fills the request's options, sends it, converts the reply.
  StatusOr<ClassifyResult> SendClassify(pb::ClassifyRequest* request,
                                        const ClassifyOptions& options,
                                        const CallOptions& call) const;

  std::shared_ptr<grpc::ChannelInterface> channel;
  std::unique_ptr<pb::Mugshot::Stub> stub;
  grpc::GenericStub generic;
  ClientOptions options;
  // Set by Create when the TLS files could not be loaded.
  Status init_error;
};

Client::Client(std::shared_ptr<grpc::ChannelInterface> channel,
               ClientOptions options)
    : impl_(std::make_unique<Impl>(std::move(channel), options)) {}

StatusOr<std::unique_ptr<Client>> Client::Connect(const std::string& target,
                                                  ClientOptions options) {
  MUGSHOT_RETURN_IF_ERROR(wire::ValidateAddress(target));
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(options.max_receive_message_bytes);
  std::shared_ptr<grpc::ChannelCredentials> credentials =
      grpc::InsecureChannelCredentials();
  if (options.tls.active()) {
    MUGSHOT_ASSIGN_OR_RETURN(credentials, TlsCredentials(options.tls));
    if (!options.tls.server_name_override.empty()) {
      args.SetSslTargetNameOverride(options.tls.server_name_override);
    }
  }
  return std::make_unique<Client>(
      grpc::CreateCustomChannel(target, credentials, args), options);
}

std::unique_ptr<Client> Client::Create(const std::string& target,
                                       ClientOptions options) {
  StatusOr<std::unique_ptr<Client>> client = Connect(target, options);
  if (client.ok()) return std::move(client).value();
  // Channels connect lazily, and Prepare fails every call before this one
  // is used, so it never carries a byte.
  auto broken = std::make_unique<Client>(
      grpc::CreateChannel(target, grpc::InsecureChannelCredentials()),
      options);
  broken->impl_->init_error = client.status();
  return broken;
}

Client::~Client() = default;
Client::Client(Client&&) noexcept = default;
Client& Client::operator=(Client&&) noexcept = default;

StatusOr<ClassifyResult> Client::Impl::SendClassify(
    pb::ClassifyRequest* request, const ClassifyOptions& options,
    const CallOptions& call) const {
  pb::ClassifyRequest& req = *request;
  pb::ClassifyOptions* o = req.mutable_options();
  o->set_metric(ToProto(options.metric));
  o->set_stages(ToProto(options.stages));
  o->set_k(options.k);
  o->set_max_objects(options.max_objects);
  o->set_disable_unknown(options.disable_unknown);
  o->set_min_confidence(options.min_confidence);
  o->set_include_indices(options.include_indices);

  grpc::ClientContext ctx;
  MUGSHOT_RETURN_IF_ERROR(Prepare(&ctx, call));
  pb::ClassifyResponse resp;
  MUGSHOT_RETURN_IF_ERROR(FromGrpc(stub->Classify(&ctx, req, &resp)));

  ClassifyResult result;
  result.objects.reserve(resp.objects_size());
  for (const pb::ObjectResult& o : resp.objects()) {
    result.objects.push_back(FromProto(o));
  }
  // The proto promises largest first; sort anyway so callers can rely on it
  // whatever server version answers.
  std::stable_sort(result.objects.begin(), result.objects.end(),
                   [](const ObjectResult& a, const ObjectResult& b) {
                     return a.points > b.points;
                   });
  result.plane = PlaneFromProto(resp.plane());
  const pb::Timings& t = resp.timings();
  result.timings = {t.segmentation_ms(), t.descriptors_ms(), t.matching_ms(),
                    t.decode_ms(), t.total_ms()};
  return result;
}

struct EncodedCloud::Impl {
  pb::Cloud msg;
};

EncodedCloud::EncodedCloud() = default;
EncodedCloud::~EncodedCloud() = default;
EncodedCloud::EncodedCloud(const EncodedCloud&) = default;
EncodedCloud& EncodedCloud::operator=(const EncodedCloud&) = default;
EncodedCloud::EncodedCloud(EncodedCloud&&) noexcept = default;
EncodedCloud& EncodedCloud::operator=(EncodedCloud&&) noexcept = default;

std::size_t EncodedCloud::bytes() const {
  return impl_ == nullptr ? 0 : impl_->msg.ByteSizeLong();
}

StatusOr<EncodedCloud> Client::Encode(const CloudInput& cloud) {
  auto impl = std::make_shared<EncodedCloud::Impl>();
  MUGSHOT_RETURN_IF_ERROR(EncodeCloud(cloud, &impl->msg));
  EncodedCloud out;
  out.impl_ = std::move(impl);
  return out;
}

StatusOr<ClassifyResult> Client::Classify(const CloudInput& cloud,
                                          const ClassifyOptions& options,
                                          const CallOptions& call) const {
  pb::ClassifyRequest req;
  MUGSHOT_RETURN_IF_ERROR(EncodeCloud(cloud, req.mutable_cloud()));
  return impl_->SendClassify(&req, options, call);
}

StatusOr<ClassifyResult> Client::Classify(const EncodedCloud& cloud,
                                          const ClassifyOptions& options,
                                          const CallOptions& call) const {
  if (cloud.empty()) {
    return InvalidArgumentError("Classify: the EncodedCloud holds no cloud");
  }
  pb::ClassifyRequest req;
  *req.mutable_cloud() = cloud.impl_->msg;
  return impl_->SendClassify(&req, options, call);
}

StatusOr<AddViewResult> Client::AddView(
    const std::string& object, const CloudInput& cloud,
    const std::map<std::string, std::string>& metadata,
    const CallOptions& call) const {
  pb::AddViewRequest req;
  req.set_object(object);
  MUGSHOT_RETURN_IF_ERROR(EncodeCloud(cloud, req.mutable_cloud()));
  for (const auto& [k, v] : metadata) (*req.mutable_metadata())[k] = v;

  grpc::ClientContext ctx;
  MUGSHOT_RETURN_IF_ERROR(impl_->Prepare(&ctx, call));
  pb::AddViewResponse resp;
  MUGSHOT_RETURN_IF_ERROR(FromGrpc(impl_->stub->AddView(&ctx, req, &resp)));
  return AddViewResult{resp.view_id(), resp.created(),
                       FromProto(resp.geometry())};
}

StatusOr<BulkResult> Client::AddViews(
    const std::function<bool(ViewUpload* out)>& next,
    const ProgressCallback& progress, const CallOptions& call) const {
  grpc::ClientContext ctx;
  MUGSHOT_RETURN_IF_ERROR(impl_->Prepare(&ctx, call));
  pb::AddViewsResponse resp;
  std::unique_ptr<grpc::ClientWriter<pb::AddViewRequest>> writer(
      impl_->stub->AddViews(&ctx, &resp));

  BulkProgress prog;
  Status local_error;
  bool stream_broken = false;
  ViewUpload view;
  while (next(&view)) {
    pb::AddViewRequest req;
    req.set_object(view.object);
    Status s = EncodeCloud(view.cloud, req.mutable_cloud());
    if (!s.ok()) {
      local_error = Status(s.code(), "view " + std::to_string(prog.sent) +
                                         " (" + view.object +
                                         "): " + s.message());
      break;
    }
    for (const auto& [k, v] : view.metadata) (*req.mutable_metadata())[k] = v;
    const size_t bytes = req.ByteSizeLong();
    // Write blocks on flow control, which paces us to the server.
    if (!writer->Write(req)) {
      stream_broken = true;  // the server ended the call; Finish says why
      break;
    }
    ++prog.sent;
    prog.bytes_sent += bytes;
    if (progress) progress(prog);
    view = ViewUpload{};
  }
  if (!local_error.ok()) {
    // Do not let a half-sent upload look complete: cancel, then report ours.
    ctx.TryCancel();
    (void)writer->Finish();
    return local_error;
  }
  if (!stream_broken) writer->WritesDone();
  MUGSHOT_RETURN_IF_ERROR(FromGrpc(writer->Finish()));

  BulkResult r;
  r.received = resp.received();
  r.created = resp.created();
  r.duplicates = resp.duplicates();
  r.failed = resp.failed();
  r.view_ids.assign(resp.view_ids().begin(), resp.view_ids().end());
  r.errors.assign(resp.errors().begin(), resp.errors().end());
  return r;
}

StatusOr<BulkResult> Client::AddViews(const std::vector<ViewUpload>& views,
                                      const ProgressCallback& progress,
                                      const CallOptions& call) const {
  size_t i = 0;
  const size_t total = views.size();
  ProgressCallback with_total;
  if (progress) {
    with_total = [&](const BulkProgress& p) {
      BulkProgress q = p;
      q.total = total;
      progress(q);
    };
  }
  return AddViews(
      [&](ViewUpload* out) {
        if (i == views.size()) return false;
        *out = views[i++];
        return true;
      },
      with_total, call);
}

StatusOr<std::vector<ObjectInfo>> Client::ListObjects(
    const CallOptions& call) const {
  grpc::ClientContext ctx;
  MUGSHOT_RETURN_IF_ERROR(impl_->Prepare(&ctx, call));
  pb::ListObjectsResponse resp;
  MUGSHOT_RETURN_IF_ERROR(FromGrpc(
      impl_->stub->ListObjects(&ctx, pb::ListObjectsRequest(), &resp)));
  std::vector<ObjectInfo> out;
  out.reserve(resp.objects_size());
  for (const pb::ObjectInfo& o : resp.objects()) {
    out.push_back({o.name(), o.view_count(), FromProto(o.mean_geometry()),
                   FromProto(o.min_geometry()), FromProto(o.max_geometry()),
                   FromProto(o.created())});
  }
  return out;
}

StatusOr<uint32_t> Client::DeleteObject(const std::string& name,
                                        const CallOptions& call) const {
  grpc::ClientContext ctx;
  MUGSHOT_RETURN_IF_ERROR(impl_->Prepare(&ctx, call));
  pb::DeleteObjectRequest req;
  req.set_name(name);
  pb::DeleteObjectResponse resp;
  MUGSHOT_RETURN_IF_ERROR(
      FromGrpc(impl_->stub->DeleteObject(&ctx, req, &resp)));
  return resp.views_deleted();
}

Status Client::DeleteView(int64_t view_id, const CallOptions& call) const {
  grpc::ClientContext ctx;
  MUGSHOT_RETURN_IF_ERROR(impl_->Prepare(&ctx, call));
  pb::DeleteViewRequest req;
  req.set_view_id(view_id);
  pb::DeleteViewResponse resp;
  return FromGrpc(impl_->stub->DeleteView(&ctx, req, &resp));
}

StatusOr<Info> Client::GetInfo(const CallOptions& call) const {
  grpc::ClientContext ctx;
  MUGSHOT_RETURN_IF_ERROR(impl_->Prepare(&ctx, call));
  pb::GetInfoResponse resp;
  MUGSHOT_RETURN_IF_ERROR(
      FromGrpc(impl_->stub->GetInfo(&ctx, pb::GetInfoRequest(), &resp)));
  Info info;
  info.version = resp.version();
  info.descriptor_settings = resp.descriptor_settings();
  info.metrics.assign(resp.metrics().begin(), resp.metrics().end());
  info.stages.assign(resp.stages().begin(), resp.stages().end());
  info.object_count = resp.object_count();
  info.view_count = resp.view_count();
  info.database_bytes = resp.database_bytes();
  info.database_path = resp.database_path();
  info.max_message_bytes = resp.max_message_bytes();
  info.change_seq = resp.change_seq();
  if (resp.has_replica()) {
    const pb::ReplicaStatus& r = resp.replica();
    info.replica = Info::Replica{r.writer(),       r.connected(),
                                 r.applied_seq(),  r.writer_seq(),
                                 r.lag_changes(),  r.last_contact_ms_ago(),
                                 r.last_error()};
  }
  return info;
}

StatusOr<HealthStatus> Client::CheckHealth(const std::string& service,
                                           const CallOptions& call) const {
  // grpc++ 1.51 ships no generated health stubs; the two messages are one
  // field each, so a generic call with hand-encoded bytes avoids bundling
  // (and possibly double-registering) health.proto.
  const std::string req_bytes = internal::EncodeHealthCheckRequest(service);
  grpc::Slice slice(req_bytes);
  grpc::ByteBuffer request(&slice, 1);
  grpc::ByteBuffer response;
  grpc::ClientContext ctx;
  MUGSHOT_RETURN_IF_ERROR(impl_->Prepare(&ctx, call));
  std::promise<grpc::Status> done;
  impl_->generic.UnaryCall(&ctx, "/grpc.health.v1.Health/Check",
                           grpc::StubOptions(), &request, &response,
                           [&done](grpc::Status s) { done.set_value(s); });
  MUGSHOT_RETURN_IF_ERROR(FromGrpc(done.get_future().get()));

  std::vector<grpc::Slice> slices;
  if (!response.Dump(&slices).ok()) {
    return InternalError("health reply could not be read");
  }
  std::string bytes;
  for (const grpc::Slice& s : slices) {
    bytes.append(reinterpret_cast<const char*>(s.begin()), s.size());
  }
  std::optional<int> status = internal::DecodeHealthCheckResponse(bytes);
  if (!status) return InternalError("malformed grpc.health.v1 reply");
  switch (*status) {
    case 1: return HealthStatus::kServing;
    case 2: return HealthStatus::kNotServing;
    case 3: return HealthStatus::kServiceUnknown;
    default: return HealthStatus::kUnknown;
  }
}

}  // namespace mugshot::client
