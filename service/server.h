// wentwrongd's server: the model registry, the gRPC service (with health
// checking and reflection), the HTTP endpoints, the metrics and the live
// dashboard's episode feed, started, reloaded and drained together.
#pragma once

#include <condition_variable>
#include <memory>
#include <mutex>
#include <optional>
#include <thread>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "grpcpp/grpcpp.h"
#include "service/episode_feed.h"
#include "service/grpc_service.h"
#include "service/http_server.h"
#include "service/metrics.h"
#include "service/online_adapter.h"
#include "service/security/gate.h"
#include "service/security/limits.h"
#include "service/security/tls_files.h"
#include "service/server_options.h"
#include "service/service_core.h"
#include "service/serving_models.h"
#include "service/store/recorder.h"
#include "service/stream_reactor.h"

namespace wentwrong::service {

class Server {
 public:
  struct Ports {
    int grpc = 0;     // 0: no network port (in-process only)
    int http = 0;     // 0: no HTTP server
    int metrics = 0;  // 0: no metrics server of its own (--metrics-address)
    int health = 0;   // 0: no probe server of its own (--health-address)
  };

  explicit Server(ServerOptions options);
  Server(const Server&) = delete;
  Server& operator=(const Server&) = delete;
  ~Server();  // Shutdown()

  // Reads the TLS files and the tokens file (InvalidArgument / NotFound
  // naming the file and problem), opens the episode store when one is named
  // (InvalidArgument for a bad URL, FailedPrecondition for a schema newer
  // than this build's; a store that cannot be reached is logged, and
  // recording waits for it), loads the model sets, then serves gRPC,
  // HTTP and the metrics port. Returns the ports bound (the chosen ones for
  // port 0). A model load failure is logged and counted, and does not stop
  // the server (/readyz answers 503 until a reload loads the default set).
  // The probe port (--health-address) is bound first.
  // Unavailable when an address cannot be bound; FailedPrecondition when
  // called twice.
  [[nodiscard]] absl::StatusOr<Ports> Start();

  // Reloads every model set: new sessions get the new versions, running
  // ones keep theirs. A failure is logged and counted; what was served
  // goes on being served. Returns the registry's status.
  absl::Status Reload();

  // Stops taking new sessions (health NOT_SERVING, /readyz 503, a new
  // Start or Identify UNAVAILABLE "draining" with the retry hint
  // ServiceCore::kRetryPushbackKey), waits up to --drain-timeout for the
  // running streams to end, ends those still running with UNAVAILABLE
  // "draining" and the same hint (waiting up to 5 s for them to be told),
  // then shuts down, cancelling streams that could not be told. Returns
  // whether every stream ended within --drain-timeout.
  bool Drain();

  // Shuts gRPC and HTTP down now, cancelling running streams, then writes
  // the recorder's queue (up to --store-flush-timeout). Idempotent.
  void Shutdown();

  // A channel to the gRPC server in this process (after Start).
  std::shared_ptr<grpc::Channel> InProcessChannel();

  const ServerOptions& options() const { return options_; }
  Metrics& metrics() { return metrics_; }
  ModelRegistry& models() { return models_; }
  ServiceCore& core() { return core_; }
  EpisodeFeed& feed() { return feed_; }
  security::Gate& gate() { return gate_; }
  store::Recorder* recorder() { return recorder_.get(); }  // null: none
  OnlineAdapter* adapter() { return adapter_.get(); }      // null: none
  size_t open_streams() const { return streams_.size(); }

 private:
  [[nodiscard]] absl::Status StartSecurity();
  [[nodiscard]] absl::Status StartGrpc(Ports* ports);
  [[nodiscard]] absl::Status StartHttp(Ports* ports);
  // A two-worker HTTP server of `options` on `address` (`flag` names it)
  // serving /metrics alone (`metrics`) or the probes alone, into `server`;
  // the port bound.
  [[nodiscard]] absl::StatusOr<int> StartSideServer(
      HttpServerOptions options, const std::string& address, const char* flag,
      bool metrics, std::unique_ptr<HttpServer>* server);
  std::shared_ptr<grpc::ServerCredentials> GrpcCredentials() const;
  void ReloadLoop();

  const ServerOptions options_;
  Metrics metrics_;
  security::Gate gate_;
  security::Limits limits_;                // counts refusals in metrics_
  std::optional<security::TlsFiles> tls_;  // set by Start when TLS is on
  ModelRegistry models_;
  EpisodeFeed feed_;
  std::unique_ptr<store::Recorder> recorder_;  // set by Start with a store
  std::unique_ptr<OnlineAdapter> adapter_;     // set by Start: --adapt-online
  ServiceCore core_;
  StreamRegistry streams_;
  AnomalyServiceImpl service_;
  std::unique_ptr<grpc::Server> grpc_;
  std::unique_ptr<HttpServer> http_;
  std::unique_ptr<HttpServer> metrics_http_;  // --metrics-address
  std::unique_ptr<HttpServer> health_http_;   // --health-address

  std::mutex mu_;
  std::condition_variable stop_reloads_;
  bool started_ ABSL_GUARDED_BY(mu_) = false;
  bool shut_down_ ABSL_GUARDED_BY(mu_) = false;
  std::thread reloader_;
};

}  // namespace wentwrong::service
