// The HTTP endpoints (cpp-httplib): health, readiness, metrics and the JSON
// API in protobuf's JSON mapping of the gRPC messages.
//
//   GET  /healthz      200 "ok" while the process runs
//   GET  /readyz       200 when the default model set is loaded and the
//                      server is not draining, else 503 with the reason
//   GET  /metrics      Prometheus text format 0.0.4
//   POST /v1/identify  IdentifyRequest JSON -> IdentifyResponse JSON
//   GET  /v1/models    ListModelsResponse JSON
//
// Errors answer {"error":{"code":"INVALID_ARGUMENT","message":"..."}} with
// the HTTP status of the code (status_codes.h); bad JSON is 400, a body
// over the limit 413.
#pragma once

#include <memory>
#include <string>
#include <thread>

#include "absl/status/statusor.h"
#include "service/service_core.h"

namespace httplib {
class Server;
}

namespace wentwrong::service {

struct HttpServerOptions {
  // host:port; port 0 picks a free port.
  std::string address = "0.0.0.0:8080";
  // Worker threads answering requests (at least 1).
  uint32_t threads = 4;
  // Largest request body; larger ones are answered 413.
  uint32_t max_body_bytes = 4 * 1024 * 1024;
};

class HttpServer {
 public:
  // `core` must outlive the server.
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
  void Route();

  ServiceCore* const core_;
  const HttpServerOptions options_;
  std::unique_ptr<httplib::Server> server_;
  std::thread thread_;
};

}  // namespace wentwrong::service
