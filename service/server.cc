#include "service/server.h"

#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/health_check_service_interface.h>

#include <algorithm>
#include <chrono>
#include <climits>
#include <iostream>
#include <utility>

#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"

namespace wentwrong::service {
namespace {

constexpr char kServiceName[] = "wentwrong.v1.AnomalyService";
void Log(const std::string& line) {
  std::cerr << "wentwrongd: " << line << std::endl;
}

ModelRegistryOptions RegistryOptions(const ServerOptions& options) {
  ModelRegistryOptions registry;
  registry.root = options.models;
  registry.default_name = options.model_set;
  registry.resume_versions = options.resume_versions;
  return registry;
}

std::string Describe(const std::vector<v1::ModelSetSummary>& sets) {
  std::vector<std::string> parts;
  for (const v1::ModelSetSummary& set : sets) {
    std::vector<std::string> engines;
    for (const v1::EngineSummary& engine : set.engines()) {
      engines.push_back(engine.engine());
    }
    parts.push_back(absl::StrFormat(
        "%s/%s (%s%s)", set.name(), set.version(), absl::StrJoin(engines, ", "),
        set.nominal_detector() ? ", detector" : ""));
  }
  return parts.empty() ? "none" : absl::StrJoin(parts, "; ");
}

// Seconds as a channel arg's milliseconds; 0 (no limit) and anything
// beyond INT_MAX ms are INT_MAX, gRPC's "unlimited".
int Millis(double seconds) {
  const double ms = seconds * 1000;
  return seconds <= 0 || ms >= static_cast<double>(INT_MAX)
             ? INT_MAX
             : static_cast<int>(ms);
}

void AddConnectionArgs(const ServerOptions& options,
                       grpc::ServerBuilder* builder) {
  builder->AddChannelArgument(GRPC_ARG_KEEPALIVE_TIME_MS,
                              Millis(options.keepalive_time_s));
  builder->AddChannelArgument(GRPC_ARG_KEEPALIVE_TIMEOUT_MS,
                              Millis(options.keepalive_timeout_s));
  builder->AddChannelArgument(GRPC_ARG_KEEPALIVE_PERMIT_WITHOUT_CALLS,
                              options.keepalive_permit_without_calls ? 1 : 0);
  builder->AddChannelArgument(
      GRPC_ARG_HTTP2_MIN_RECV_PING_INTERVAL_WITHOUT_DATA_MS,
      options.min_ping_interval_s <= 0 ? 0
                                       : Millis(options.min_ping_interval_s));
  builder->AddChannelArgument(GRPC_ARG_MAX_CONNECTION_IDLE_MS,
                              Millis(options.max_connection_idle_s));
  builder->AddChannelArgument(GRPC_ARG_MAX_CONNECTION_AGE_MS,
                              Millis(options.max_connection_age_s));
  builder->AddChannelArgument(GRPC_ARG_MAX_CONNECTION_AGE_GRACE_MS,
                              Millis(options.max_connection_age_grace_s));
}

// Removes the reflection service, which InitProtoReflectionServerBuilderPlugin
// adds to every server of the process, from one server.
class WithoutReflection final : public grpc::ServerBuilderOption {
 public:
  void UpdateArguments(grpc::ChannelArguments*) override {}
  void UpdatePlugins(std::vector<std::unique_ptr<grpc::ServerBuilderPlugin>>*
                         plugins) override {
    plugins->erase(
        std::remove_if(plugins->begin(), plugins->end(),
                       [](const std::unique_ptr<grpc::ServerBuilderPlugin>& p) {
                         return p->name() == "proto_server_reflection";
                       }),
        plugins->end());
  }
};

}  // namespace

Server::Server(ServerOptions options)
    : options_(std::move(options)),
      gate_(*metrics_.registry()),
      limits_(options_.limits,
              [this](security::Limit limit) {
                metrics_.LimitRefused(security::LimitName(limit));
              }),
      models_(RegistryOptions(options_)),
      feed_(options_.dashboard),
      core_(&models_, &metrics_, options_.max_sessions, options_.session,
            &feed_),
      streams_(options_.idle_timeout_s, options_.work_threads),
      service_(&core_, &streams_, &gate_, &limits_) {}

Server::~Server() { Shutdown(); }

absl::StatusOr<Server::Ports> Server::Start() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (started_) return absl::FailedPreconditionError("started twice");
    started_ = true;
  }
  if (absl::Status status = StartSecurity(); !status.ok()) return status;
  if (!options_.store.url.empty()) {
    store::RecorderOptions store = options_.store;
    store.log = Log;
    recorder_ = std::make_unique<store::Recorder>(std::move(store),
                                                  *metrics_.registry());
    if (absl::Status status = recorder_->Start(); !status.ok()) {
      return absl::Status(status.code(),
                          absl::StrFormat("--store: %s", status.message()));
    }
    core_.SetRecorder(recorder_.get(), options_.recording);
    Log("recording episodes to " + options_.store.url);
  }
  if (options_.adapt_online) {
    if (recorder_ == nullptr) {
      return absl::InvalidArgumentError(
          "--adapt-online needs the episode store (not --no-store)");
    }
    OnlineAdapterOptions adapt;
    adapt.root = options_.models;
    adapt.max_pending = options_.adapt_queue;
    adapter_ = std::make_unique<OnlineAdapter>(std::move(adapt), &models_,
                                               [this] { (void)Reload(); });
    OnlineAdapter* adapter = adapter_.get();
    recorder_->SetFeedbackListener(
        [adapter](const store::StoredEpisode& e, const v1::Feedback& f) {
          adapter->Enqueue(e, f);
        });
    Log("--adapt-online: feedback updates crf-arow in a new version");
  }
  (void)Reload();
  Ports ports;
  if (absl::Status status = StartGrpc(&ports); !status.ok()) return status;
  if (absl::Status status = StartHttp(&ports); !status.ok()) return status;
  if (options_.reload_every_s > 0) {
    reloader_ = std::thread([this] { ReloadLoop(); });
  }
  Log(absl::StrFormat(
      "listening: gRPC port %d, HTTP port %d%s%s (%s, %s)", ports.grpc,
      ports.http,
      ports.metrics > 0 ? absl::StrFormat(", metrics port %d", ports.metrics)
                        : "",
      ports.health > 0 ? absl::StrFormat(", health port %d", ports.health) : "",
      !tls_.has_value()                ? "plaintext"
      : options_.tls_client_ca.empty() ? "TLS"
                                       : "mutual TLS",
      gate_.tokens_enabled()
          ? absl::StrFormat("%d bearer tokens", gate_.store().size())
          : "no tokens checked"));
  return ports;
}

absl::Status Server::StartSecurity() {
  const bool cert = !options_.tls_cert.empty();
  const bool key = !options_.tls_key.empty();
  if (cert != key) {
    return absl::InvalidArgumentError(
        cert ? "--tls-cert needs --tls-key (the certificate's private key)"
             : "--tls-key needs --tls-cert (the key's certificate)");
  }
  if (!cert && !options_.tls_client_ca.empty()) {
    return absl::InvalidArgumentError(
        "--tls-client-ca needs --tls-cert and --tls-key (client "
        "certificates are checked in a TLS handshake)");
  }
  if (cert) {
    absl::StatusOr<security::TlsFiles> files = security::ReadTlsFiles(
        options_.tls_cert, options_.tls_key, options_.tls_client_ca);
    if (!files.ok()) return files.status();
    tls_ = *std::move(files);
  }
  security::TokenStoreOptions tokens;
  tokens.path = options_.tokens_file;
  tokens.reload_every_s = options_.tokens_reload_every_s;
  tokens.log = Log;
  if (absl::Status status = gate_.Open(std::move(tokens)); !status.ok()) {
    return absl::InvalidArgumentError(
        absl::StrFormat("--tokens-file: %s", status.message()));
  }
  return absl::OkStatus();
}

absl::Status Server::StartHttp(Ports* ports) {
  HttpServerOptions http;
  // Each open event stream holds a worker: the dashboard's watchers get
  // workers of their own beyond --threads.
  http.threads = (options_.threads > 0
                      ? options_.threads
                      : std::max(2u, std::thread::hardware_concurrency())) +
                 options_.dashboard.max_watchers;
  http.max_body_bytes = options_.max_message_bytes;
  http.connection = options_.http_connection;
  http.dashboard_dir = options_.dashboard_dir;
  http.gate = &gate_;
  http.limits = &limits_;
  if (tls_.has_value()) {
    http.tls_cert = tls_->cert_path;
    http.tls_key = tls_->key_path;
    http.tls_client_ca = tls_->client_ca_path;
  }
  const bool own_metrics = !options_.metrics_address.empty();
  if (!options_.health_address.empty()) {
    absl::StatusOr<int> port =
        StartSideServer(http, options_.health_address, "health-address",
                        /*metrics=*/false, &health_http_);
    if (!port.ok()) return port.status();
    ports->health = *port;
  }
  if (!options_.http_address.empty()) {
    HttpServerOptions main = http;
    main.address = options_.http_address;
    main.serve_metrics = !own_metrics;
    http_ = std::make_unique<HttpServer>(&core_, main);
    absl::StatusOr<int> port = http_->Start();
    if (!port.ok()) return port.status();
    ports->http = *port;
  }
  if (own_metrics) {
    absl::StatusOr<int> port =
        StartSideServer(http, options_.metrics_address, "metrics-address",
                        /*metrics=*/true, &metrics_http_);
    if (!port.ok()) return port.status();
    ports->metrics = *port;
  }
  return absl::OkStatus();
}

absl::StatusOr<int> Server::StartSideServer(
    HttpServerOptions options, const std::string& address, const char* flag,
    bool metrics, std::unique_ptr<HttpServer>* server) {
  options.address = address;
  options.address_flag = flag;
  options.serve_api = false;
  options.serve_probes = !metrics;
  options.serve_metrics = metrics;
  options.threads = 2;
  options.dashboard_dir.clear();
  *server = std::make_unique<HttpServer>(&core_, options);
  return (*server)->Start();
}

std::shared_ptr<grpc::ServerCredentials> Server::GrpcCredentials() const {
  if (!tls_.has_value()) return grpc::InsecureServerCredentials();
  grpc::SslServerCredentialsOptions ssl(
      tls_->client_ca_pem.empty()
          ? GRPC_SSL_DONT_REQUEST_CLIENT_CERTIFICATE
          : GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY);
  ssl.pem_root_certs = tls_->client_ca_pem;
  ssl.pem_key_cert_pairs.push_back(
      {tls_->private_key_pem, tls_->cert_chain_pem});
  return grpc::SslServerCredentials(ssl);
}

absl::Status Server::StartGrpc(Ports* ports) {
  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  int port = 0;
  if (!options_.grpc_address.empty()) {
    builder.AddListeningPort(options_.grpc_address, GrpcCredentials(), &port);
  }
  builder.SetMaxReceiveMessageSize(
      static_cast<int>(options_.max_message_bytes));
  AddConnectionArgs(options_, &builder);
  // Reflection answers without a credential: not offered when tokens are
  // checked (docs/security.md).
  if (gate_.tokens_enabled()) {
    builder.SetOption(std::make_unique<WithoutReflection>());
  }
  builder.RegisterService(&service_);
  grpc_ = builder.BuildAndStart();
  if (grpc_ == nullptr || (!options_.grpc_address.empty() && port == 0)) {
    return absl::UnavailableError(absl::StrFormat(
        "cannot listen on %s (--grpc-address)", options_.grpc_address));
  }
  if (grpc::HealthCheckServiceInterface* health =
          grpc_->GetHealthCheckService()) {
    health->SetServingStatus(true);
    health->SetServingStatus(kServiceName, true);
  }
  ports->grpc = port;
  return absl::OkStatus();
}

absl::Status Server::Reload() {
  std::vector<VersionOutcome> outcomes;
  absl::Status status = models_.Reload(&outcomes);
  metrics_.ModelReload(status.ok());
  // Each version once, when a reload first meets it.
  for (const VersionOutcome& v : outcomes) {
    metrics_.ModelVersion(v.loaded ? "loaded" : "broken");
    Log(v.loaded ? absl::StrFormat("model set %s version %s loaded", v.set,
                                   v.version)
                 : absl::StrFormat("model set %s version %s is damaged and "
                                   "passed over: %s",
                                   v.set, v.version, v.reason));
  }
  const std::vector<v1::ModelSetSummary> sets = models_.List();
  metrics_.SetModels(sets);
  if (status.ok()) {
    Log("model sets loaded from " + options_.models.string() + ": " +
        Describe(sets));
  } else {
    Log(absl::StrFormat("reload failed, serving %s: %s", Describe(sets),
                        status.ToString()));
  }
  return status;
}

void Server::ReloadLoop() {
  const auto period = std::chrono::duration<double>(options_.reload_every_s);
  std::unique_lock<std::mutex> lock(mu_);
  while (!shut_down_) {
    if (stop_reloads_.wait_for(lock, period, [this]() { return shut_down_; })) {
      break;
    }
    lock.unlock();
    (void)Reload();
    lock.lock();
  }
}

bool Server::Drain() {
  core_.StartDraining();
  if (grpc_ != nullptr) {
    if (grpc::HealthCheckServiceInterface* health =
            grpc_->GetHealthCheckService()) {
      health->SetServingStatus(false);
      health->SetServingStatus(kServiceName, false);
    }
  }
  Log(
      absl::StrFormat("draining: %d streams open, waiting up to %g s "
                      "(--drain-timeout)",
                      streams_.size(), options_.drain_timeout_s));
  const bool ended = streams_.WaitEmpty(options_.drain_timeout_s);
  if (!ended) {
    // Told UNAVAILABLE with a retry hint, so that clients replay the
    // episode elsewhere; Shutdown cancels those that cannot be told.
    const size_t cut = streams_.EndAll(grpc::Status(
        grpc::StatusCode::UNAVAILABLE,
        absl::StrFormat("draining: the server is shutting down and its "
                        "--drain-timeout of %g s passed; retry the episode on "
                        "another replica",
                        options_.drain_timeout_s)));
    Log(absl::StrFormat(
        "drain timeout: %d streams told UNAVAILABLE, waiting up to %g s for "
        "their status to be sent",
        cut, options_.drain_tell_timeout_s));
    // A told stream ends once its write in flight completes; Shutdown
    // would close the connection under it.
    (void)streams_.WaitEmpty(options_.drain_tell_timeout_s);
  }
  Shutdown();
  return ended;
}

void Server::Shutdown() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (shut_down_) return;
    shut_down_ = true;
  }
  stop_reloads_.notify_all();
  if (reloader_.joinable()) reloader_.join();
  if (grpc_ != nullptr) {
    grpc_->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(1));
    grpc_->Wait();
  }
  feed_.Shutdown();  // ends the event streams, which hold HTTP workers
  if (http_ != nullptr) http_->Stop();
  if (metrics_http_ != nullptr) metrics_http_->Stop();
  if (health_http_ != nullptr) health_http_->Stop();
  if (adapter_ != nullptr) adapter_->Stop();
  if (recorder_ != nullptr) {
    // Every stream has ended and handed its recording over.
    recorder_->Stop(options_.store_flush_timeout_s);
  }
  Log("stopped");
}

std::shared_ptr<grpc::Channel> Server::InProcessChannel() {
  return grpc_->InProcessChannel(grpc::ChannelArguments());
}

}  // namespace wentwrong::service
