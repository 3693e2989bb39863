#include "access.h"

#include <spdlog/spdlog.h>

#include <utility>

namespace mugshot::server {

void AddAccessFlags(CLI::App& app, AccessFlags* flags) {
  app.add_option("--tls-cert", flags->tls.cert,
                 "PEM certificate chain (leaf first): serve TLS instead of "
                 "plaintext; needs --tls-key");
  app.add_option("--tls-key", flags->tls.key,
                 "PEM private key (unencrypted) of --tls-cert");
  app.add_option("--tls-ca", flags->tls.ca,
                 "PEM CA bundle: mutual TLS, every client must present a "
                 "certificate signed by it; needs --tls-cert");
  app.add_option("--auth-token-file", flags->token_file,
                 "require 'authorization: Bearer <token>' on every "
                 "mugshot.v1 call, tokens and roles from this file (format "
                 "below); health and reflection stay open");
  app.footer(kTokenFileHelp);
}

StatusOr<AccessSettings> LoadAccess(const AccessFlags& flags) {
  const TlsFiles& tls = flags.tls;
  if (tls.cert.empty() != tls.key.empty()) {
    return InvalidArgumentError(
        "--tls-cert and --tls-key go together: give both or neither");
  }
  if (!tls.ca.empty() && tls.cert.empty()) {
    return InvalidArgumentError(
        "--tls-ca (mutual TLS) needs --tls-cert and --tls-key");
  }
  AccessSettings out;
  if (tls.cert.empty()) {
    out.credentials = grpc::InsecureServerCredentials();
  } else {
    MUGSHOT_ASSIGN_OR_RETURN(out.credentials, MakeServerCredentials(tls));
    out.tls = true;
    out.mutual_tls = !tls.ca.empty();
  }
  if (!flags.token_file.empty()) {
    MUGSHOT_ASSIGN_OR_RETURN(Authorizer auth,
                             Authorizer::FromFile(flags.token_file));
    out.authorizer = std::make_shared<const Authorizer>(std::move(auth));
  }
  return out;
}

void WarnIfExposed(const std::string& host, const AccessSettings& settings) {
  if (IsLoopbackHost(host)) return;
  if (!settings.tls) {
    spdlog::warn(
        "serving {} in plaintext: anyone on the network can read the "
        "traffic{}; use --tls-cert/--tls-key (and --auth-token-file)",
        host, settings.authorizer ? ", including the bearer tokens" : "");
  } else if (!settings.authorizer && !settings.mutual_tls) {
    spdlog::warn(
        "serving {} with TLS but no --auth-token-file or --tls-ca: any "
        "client that can connect may add and delete views",
        host);
  }
}

void LogAccess(const AccessSettings& settings) {
  const char* transport = settings.mutual_tls ? "mutual TLS"
                          : settings.tls      ? "TLS"
                                              : "plaintext";
  if (settings.authorizer) {
    spdlog::info("access: {}, bearer tokens required ({} read, {} write)",
                 transport, settings.authorizer->read_tokens(),
                 settings.authorizer->write_tokens());
  } else {
    spdlog::info("access: {}, no token required", transport);
  }
}

}  // namespace mugshot::server
