// The connections of an HTTP listener. cpp-httplib parses the requests and
// calls the handlers, but the loop over a connection's requests is ours,
// because httplib 0.11 bounds neither the time nor the bytes a client may
// take to send a request (its read timeout is per recv, its line reader
// grows without limit, the number of headers is not counted):
//   - the request line and headers must arrive within
//     header_timeout_s and max_header_bytes (else 408 / 431, then close);
//     a new connection's deadline counts from its accept, so that time
//     queued for a worker counts too and no connection waits behind slow
//     ones for much longer than header_timeout_s;
//   - a body must arrive within body_timeout_s, and its bytes on the wire
//     (chunk framing included) are cut at max_body_wire_bytes;
//   - a kept-alive connection waits keepalive_timeout_s for its next
//     request, and gives its worker up at once when accepted connections
//     wait for one, so idle connections never starve new ones;
//   - a request asking for several byte ranges gets none (httplib would
//     answer each range with a copy of the body, built in memory; the
//     handlers refuse such a request, 416);
//   - TCP_NODELAY is set (keep-alive answers are not held back by
//     Nagle's algorithm against the client's delayed ACKs);
//   - a handler can close the connection after its answer
//     (CloseAfterResponse): a refused body that was not read must not be
//     taken for the next request.
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>

namespace httplib {
class Server;
struct Response;
}  // namespace httplib

namespace wentwrong::service {

struct HttpConnectionOptions {
  // The request line and headers must arrive within this many seconds of
  // the accept, time queued for a worker included (of their first byte, on
  // a kept-alive connection) (--http-header-timeout).
  double header_timeout_s = 10;
  // Request line and headers together, bytes (--http-max-header-bytes);
  // this bounds the number of headers too.
  uint32_t max_header_bytes = 64 * 1024;
  // A body must arrive within this many seconds of its headers
  // (--http-body-timeout).
  double body_timeout_s = 30;
  // Bytes of a body on the wire, chunk framing included; the server sets
  // it from --max-message-bytes (2x plus max_header_bytes).
  uint64_t max_body_wire_bytes = 8 * 1024 * 1024;
  // A write that cannot go on for this long ends the connection
  // (--http-write-timeout), which is also how a watcher that stopped
  // reading its event stream is let go.
  double write_timeout_s = 10;
  // A kept-alive connection waits this long for its next request
  // (--http-keepalive-timeout; 0: one request per connection), and not at
  // all while accepted connections wait for a worker.
  double keepalive_timeout_s = 5;
  // Requests on one connection before it is closed
  // (--http-keepalive-max-requests).
  uint32_t keepalive_max_requests = 100;
};

// Why the current request could not be read, for its error answer.
enum class ReadTrouble {
  kNone,
  kHeaderTimeout,   // 408
  kHeaderTooLarge,  // 431
  kBodyTimeout,     // 408
  kBodyTooLarge,    // 413
};

// The trouble of the request the calling thread serves (kNone outside a
// connection's thread).
ReadTrouble CurrentReadTrouble();

// Sets `Connection: close` on `res` and closes the connection the calling
// thread serves once `res` is written. With `body_unread` (and after a
// request that could not be read) the server first stops sending and
// reads and drops what the client still sends, for up to 1 s or 1 MiB, so
// that the client reads the answer rather than a reset.
void CloseAfterResponse(httplib::Response& res, bool body_unread);

// An httplib server (HTTPS with `tls_cert` and `tls_key`, asking for client
// certificates signed by `tls_client_ca` when that is set) whose
// connections follow `options`, served by `threads` workers.
std::unique_ptr<httplib::Server> NewHttpServer(
    const HttpConnectionOptions& options, size_t threads,
    const std::filesystem::path& tls_cert, const std::filesystem::path& tls_key,
    const std::filesystem::path& tls_client_ca);

}  // namespace wentwrong::service
