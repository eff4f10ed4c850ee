// The options of wentwrongd: one field per flag, each with its default.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>

#include "service/episode_feed.h"
#include "service/episode_recording.h"
#include "service/http_connection.h"
#include "service/security/limits.h"
#include "service/session.h"
#include "service/store/recorder.h"

namespace wentwrong::service {

struct ServerOptions {
  // Where gRPC listens (--grpc-address); port 0 picks a free port, which
  // Server::Start reports. Empty: no network port (in-process only).
  std::string grpc_address = "0.0.0.0:50051";
  // Where the HTTP endpoints listen (--http-address); port 0 picks a free
  // port. Empty: no HTTP server.
  std::string http_address = "0.0.0.0:8080";
  // Folder of <name>/<version>/ model sets (--models).
  std::filesystem::path models = "models";
  // The model set a Start without model_set gets (--model-set).
  std::string model_set = "default";
  // Most sessions open at once, streams and whole-episode calls together
  // (--max-sessions); more are refused with RESOURCE_EXHAUSTED.
  uint32_t max_sessions = 10'000;
  // Largest request message, gRPC or HTTP body (--max-message-bytes);
  // larger ones get RESOURCE_EXHAUSTED (HTTP 413).
  uint32_t max_message_bytes = 4 * 1024 * 1024;
  // Limits against abuse per connection and per token (docs/security.md,
  // "Limits"): --max-streams-per-connection, --max-streams-per-token,
  // --max-messages-per-second-per-connection,
  // --max-messages-per-second-per-token (0: none, the default of each) and
  // --message-burst-seconds (60); a token's own limits in the tokens file
  // win over the per-token flags.
  security::LimitsOptions limits;
  // A stream without a request for this long ends with DEADLINE_EXCEEDED
  // (--idle-timeout, seconds; 0 never).
  double idle_timeout_s = 60;
  // How long a drain waits for running streams before it cancels them
  // (--drain-timeout, seconds).
  double drain_timeout_s = 30;
  // How long a drain past drain_timeout_s then waits for the streams it
  // ended to send their UNAVAILABLE (a write in flight completes first)
  // before the gRPC server's shutdown cancels what is left
  // (--drain-tell-timeout, seconds).
  double drain_tell_timeout_s = 5;
  // Connection management, so that a load balancer can rebalance
  // long-lived connections and dead peers are found (gRPC channel args on
  // the server; 0 for the times below: no limit).
  // The server pings a connection idle this long (--keepalive-time, s;
  // GRPC_ARG_KEEPALIVE_TIME_MS) and closes it when the ack takes longer
  // than --keepalive-timeout s (GRPC_ARG_KEEPALIVE_TIMEOUT_MS).
  double keepalive_time_s = 60;
  double keepalive_timeout_s = 20;
  // Client pings are accepted on a connection without calls
  // (--keepalive-permit-without-calls) no more often than
  // --min-ping-interval s (GRPC_ARG_KEEPALIVE_PERMIT_WITHOUT_CALLS,
  // GRPC_ARG_HTTP2_MIN_RECV_PING_INTERVAL_WITHOUT_DATA_MS); more frequent
  // pings are strikes, and two strikes close the connection (GOAWAY
  // "too_many_pings").
  bool keepalive_permit_without_calls = true;
  double min_ping_interval_s = 10;
  // A connection without calls for this long is closed with GOAWAY
  // (--max-connection-idle, s; GRPC_ARG_MAX_CONNECTION_IDLE_MS).
  double max_connection_idle_s = 300;
  // A connection this old (gRPC adds +-10% jitter) is sent GOAWAY: its
  // running calls go on, new ones go to a new connection, which a load
  // balancer may place on another replica (--max-connection-age, s;
  // GRPC_ARG_MAX_CONNECTION_AGE_MS). Calls still running
  // --max-connection-age-grace s later are cut
  // (GRPC_ARG_MAX_CONNECTION_AGE_GRACE_MS).
  double max_connection_age_s = 600;
  double max_connection_age_grace_s = 300;
  // Versions before the served one that a resumed stream may still run on
  // (--resume-versions; ModelRegistryOptions::resume_versions).
  uint32_t resume_versions = 2;
  // Reload the model sets this often (--reload-every, seconds; 0 never;
  // SIGHUP reloads in wentwrongd either way).
  double reload_every_s = 0;
  // Worker threads of the HTTP server, and the most threads gRPC may use
  // for its callbacks (--threads; 0: the number of CPUs).
  uint32_t threads = 0;
  // Threads that start the streams' sessions and make their
  // identifications (at the first detection and at End) so that gRPC's
  // callback threads go on answering the other streams meanwhile
  // (--work-threads; service/work_pool.h). They run at a lower priority
  // (nice + WorkPool::kNiceIncrement). Two, so that one long End (a
  // quarter of a second at 100,000 steps) does not hold every other
  // stream's Start behind it. 0: inline on the callback threads.
  int work_threads = 2;
  // The live dashboard's limits: --dashboard-max-watchers (default 16),
  // --dashboard-queue (1024 step events per watcher), --dashboard-recent
  // (100 identifications); docs/dashboard.md.
  EpisodeFeedOptions dashboard;
  // The dashboard page's folder, served at / (--dashboard-dir; wentwrongd's
  // default is <its bin/>/../dashboard when that exists). Empty: no page
  // (the /v1/episodes endpoints are served either way).
  std::filesystem::path dashboard_dir;
  // TLS (docs/security.md): the server's certificate chain and private
  // key, PEM (--tls-cert, --tls-key; both or neither). Set, gRPC and HTTP
  // (and the metrics port) serve TLS only. Empty: plaintext.
  std::filesystem::path tls_cert;
  std::filesystem::path tls_key;
  // Mutual TLS (--tls-client-ca): clients must present a certificate
  // signed by a CA of this PEM file, on gRPC and HTTP. Empty: no client
  // certificates asked for. Needs --tls-cert.
  std::filesystem::path tls_client_ca;
  // Bearer tokens (--tokens-file; format in service/security/token_store.h).
  // Empty: no token is checked, every caller is "anonymous" with every
  // scope.
  std::filesystem::path tokens_file;
  // How often the tokens file is looked at for a change
  // (--tokens-reload-every, seconds; 0: never). Default 5.
  double tokens_reload_every_s = 5;
  // Where /metrics is served (--metrics-address, host:port, port 0 picks
  // one): an HTTP server of its own with the same TLS and token rules, and
  // /metrics is no longer on --http-address. Empty: on --http-address.
  std::string metrics_address;
  // Where /healthz and /readyz are also served (--health-address,
  // host:port, port 0 picks one): an HTTP server of its own with two
  // workers, so that the probes answer however the clients of
  // --http-address use its workers. Empty: on --http-address only.
  std::string health_address;
  // Deadlines and byte limits of every HTTP connection (http_connection.h):
  // --http-header-timeout (10 s), --http-max-header-bytes (65536),
  // --http-body-timeout (30 s), --http-write-timeout (10 s),
  // --http-keepalive-timeout (5 s), --http-keepalive-max-requests (100).
  HttpConnectionOptions http_connection;
  // Per-session limits and thresholds: --max-steps (default 100000),
  // --max-objects (64), --unknown-confidence (0.5), --max-batch-samples
  // (256 raw samples per raw_batch request); raw fusion in
  // session.raw: --raw-max-wait (0.3 s), --max-audio-chunk-bytes (65536),
  // --max-detections (64), --raw-max-time-jump (5 s).
  SessionOptions session;
  // The episode store (docs/store.md). store.url empty: nothing is
  // recorded (the library's default; wentwrongd's is
  // sqlite:<--state-dir>/episodes.db, --store URL names another, --no-store
  // none). --store-queue (1000 episodes), --store-queue-bytes (256 MiB),
  // --store-retention (30 days; 0 keeps them).
  store::RecorderOptions store;
  // --store-max-episode-bytes (16 MiB per episode's recording).
  RecordingOptions recording;
  // How long a shutdown waits for the queue to be written before what is
  // left is counted as not recorded (--store-flush-timeout, seconds).
  double store_flush_timeout_s = 5;
  // --adapt-online (default off): feedback on a served class updates a
  // copy of the served set's crf-arow at once, written as a new version
  // and reloaded (service/online_adapter.h; needs the store).
  // --adapt-queue (16): feedback waiting to be applied.
  bool adapt_online = false;
  int adapt_queue = 16;
};

}  // namespace wentwrong::service
