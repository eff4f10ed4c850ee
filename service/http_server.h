// The HTTP endpoints (cpp-httplib): health, readiness, metrics, the JSON
// API in protobuf's JSON mapping of the gRPC messages, and the live
// dashboard (docs/dashboard.md).
//
//   GET  /healthz      200 "ok" while the process runs
//   GET  /readyz       200 when the default model set is loaded and the
//                      server is not draining, else 503 with the reason
//   GET  /metrics      Prometheus text format 0.0.4
//   POST /v1/identify  IdentifyRequest JSON -> IdentifyResponse JSON
//   GET  /v1/models    ListModelsResponse JSON
//   GET  /v1/episodes  the running episodes (JSON)
//   GET  /v1/episodes/{id}/events
//                      text/event-stream of one running episode: snapshot,
//                      step, identification, missed and end events
//   GET  /v1/identifications
//                      the fleet's recent identifications (JSON)
//   GET  /v1/history   the recorded episodes (ListHistoryResponse JSON;
//                      ?robot=&site=&cause=&since=&until=&labelled=
//                      &page_size=&page_token=; docs/store.md)
//   GET  /v1/history/summary
//                      the fleet's episodes counted over time, the worst
//                      robots, the totals (HistorySummaryResponse JSON;
//                      ?robot=&site=&since=&until=&bucket=&by=&robots=)
//   GET  /v1/history/{id}
//                      one recorded episode (GetHistoryResponse JSON)
//   POST /v1/history/{id}/feedback
//                      {"cause":..., "onset_seconds":..., "note":...}
//                      -> FeedbackResponse JSON
//   GET  / and /<file> the dashboard page and its assets (dashboard_dir)
//
// Errors answer {"error":{"code":"INVALID_ARGUMENT","message":"..."}} with
// the HTTP status of the code (status_codes.h); bad JSON is 400, a body
// over the limit 413 (however it is framed: Content-Length or chunked), a
// body that is not application/json 415, one without Content-Length or
// chunked framing 411. The token and these checks come before any of the
// body is read, and a refused body closes the connection. A request to
// another endpoint that carries (or, for POST, PUT, PATCH, DELETE, could
// carry) a body is refused before it is read, and so is a path with a
// control character (400; %00 decodes to one), and so are several byte
// ranges (416: httplib would copy the answer once per range). Headers, bodies
// and idle connections have deadlines and byte limits (http_connection.h).
//
// The probes /healthz and /readyz can also have a listener of their own
// (serve_probes alone), whose workers the API's clients cannot occupy.
//
// With tokens (HttpServerOptions.gate), every endpoint but /healthz,
// /readyz and the dashboard's files needs `Authorization: Bearer <token>`
// with its scope: /v1/identify stream; /v1/models, /v1/episodes...,
// /v1/identifications, GET /v1/history... read; the feedback label;
// /metrics metrics. No or an unknown token: 401
// with `WWW-Authenticate: Bearer`; a token without the scope: 403.
#pragma once

#include <atomic>
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <thread>

#include "absl/status/statusor.h"
#include "service/http_connection.h"
#include "service/security/gate.h"
#include "service/security/limits.h"
#include "service/service_core.h"

namespace httplib {
class ContentReader;
class Server;
struct Request;
struct Response;
}  // namespace httplib

namespace wentwrong::service {

struct HttpServerOptions {
  // host:port; port 0 picks a free port.
  std::string address = "0.0.0.0:8080";
  // Worker threads answering requests (at least 1).
  uint32_t threads = 4;
  // Largest request body; larger ones are answered 413.
  uint32_t max_body_bytes = 4 * 1024 * 1024;
  // The dashboard's files, served at / (index.html) and /<path>; paths
  // leaving the folder are refused (404). Empty: no page.
  std::filesystem::path dashboard_dir;
  // How often an idle event stream gets a comment line, which is how a
  // watcher that went away is noticed (milliseconds).
  uint32_t event_keepalive_ms = 1000;
  // The flag `address` came from, for errors. Default "http-address".
  std::string address_flag = "http-address";
  // Which endpoints are served: the API, the dashboard and its streams
  // (serve_api), /healthz and /readyz (serve_probes), /metrics
  // (serve_metrics). Default all.
  bool serve_api = true;
  bool serve_probes = true;
  bool serve_metrics = true;
  // Deadlines and byte limits of each connection (http_connection.h);
  // max_body_wire_bytes is set from max_body_bytes.
  HttpConnectionOptions connection;
  // HTTPS with this certificate chain and key (PEM files, checked before:
  // security/tls_files.h); empty: plain HTTP. With tls_client_ca, clients
  // must present a certificate a CA in that file signed.
  std::filesystem::path tls_cert;
  std::filesystem::path tls_key;
  std::filesystem::path tls_client_ca;
  // The credential check; null: none (every caller is anonymous). Must
  // outlive the server.
  const security::Gate* gate = nullptr;
  // Charged one message by each POST /v1/identify (keyed by the remote
  // address:port and the caller's token; refused: 429 naming the limit);
  // null: no limits. Must outlive the server.
  security::Limits* limits = nullptr;
};

class HttpServer {
 public:
  // `core` (and its feed, if any) must outlive the server. Each open event
  // stream holds one of the worker threads: the server should have
  // --dashboard-max-watchers more than the other requests need.
  HttpServer(ServiceCore* core, HttpServerOptions options);
  HttpServer(const HttpServer&) = delete;
  HttpServer& operator=(const HttpServer&) = delete;
  ~HttpServer();  // Stop()

  // Binds the address and serves on a thread of its own. Returns the
  // port bound; InvalidArgument for an address without a port,
  // Unavailable when the address cannot be bound.
  [[nodiscard]] absl::StatusOr<int> Start();
  // Stops listening and waits for the serving thread. Idempotent.
  void Stop();

 private:
  using Handler = std::function<void(
      const httplib::Request&, httplib::Response&, const security::Principal&)>;
  // The caller's principal for `scope`; nullopt when `res` holds the
  // refusal (401 with WWW-Authenticate, or 403).
  std::optional<security::Principal> Authorize(const httplib::Request& req,
                                               security::Scope scope,
                                               httplib::Response& res) const;
  // `handler` behind the credential check for `scope`.
  std::function<void(const httplib::Request&, httplib::Response&)> Guarded(
      security::Scope scope, Handler handler) const;
  // `options` with connection.max_body_wire_bytes set from max_body_bytes.
  static HttpServerOptions WithWireLimit(HttpServerOptions options);
  void Route();
  void RouteIdentify();
  void RouteDashboard();
  // Refuses, before its body is read, a request no handler reads a body
  // of, a path with a control character and several byte ranges (416);
  // true when it answered.
  bool PreRoute(const httplib::Request& req, httplib::Response& res) const;
  // The scope of a request whose handler reads a JSON body
  // (POST /v1/identify: stream; POST /v1/history/{id}/feedback: label),
  // none for every other request.
  std::optional<security::Scope> BodyScope(const httplib::Request& req) const;
  // The checks of a JSON body's request before the body is read: the token
  // for `scope`, the media type and the framing. False when `res` holds
  // the refusal.
  bool AdmitBody(const httplib::Request& req, security::Scope scope,
                 httplib::Response& res, security::Principal* principal) const;
  // AdmitBody, then the body read through `content` and cut at
  // --max-message-bytes however it is framed; none when `res` holds the
  // refusal (413, 408 or 400; the connection is then closed).
  std::optional<std::string> ReadBody(const httplib::Request& req,
                                      security::Scope scope,
                                      const httplib::ContentReader& content,
                                      httplib::Response& res,
                                      security::Principal* principal) const;
  void RouteHistory();

  ServiceCore* const core_;
  const HttpServerOptions options_;
  std::unique_ptr<httplib::Server> server_;
  std::atomic<bool> stopping_{false};
  std::thread thread_;
};

}  // namespace wentwrong::service
