// A raw HTTP/1.1 client over a loopback TCP socket, for tests that must
// send what a well-behaved client library would not: partial or endless
// bodies, slow or oversized headers, bytes after a refusal.
#pragma once

#include <chrono>
#include <map>
#include <optional>
#include <string>
#include <string_view>

namespace wentwrong::testing {

struct RawResponse {
  int status = 0;
  std::map<std::string, std::string> headers;  // names in lower case
  std::string body;
};

class RawHttp {
 public:
  // Connects to 127.0.0.1:`port`; connected() says whether it did.
  explicit RawHttp(int port);
  RawHttp(const RawHttp&) = delete;
  RawHttp& operator=(const RawHttp&) = delete;
  ~RawHttp();

  bool connected() const { return fd_ >= 0; }
  // Sends all of `bytes`; false when the connection is closed or reset.
  bool Send(std::string_view bytes);
  // Whether bytes (or the close) from the server wait to be read.
  bool Readable();
  // One answer: its status line, headers and body (by Content-Length,
  // chunked, or up to the close), waiting up to `timeout` for each read;
  // nullopt when none (or only part of one) came.
  std::optional<RawResponse> Read(
      std::chrono::seconds timeout = std::chrono::seconds(30));
  // Whether the server closes the connection within `timeout` (bytes
  // before the close are dropped).
  bool ClosedByServer(std::chrono::seconds timeout = std::chrono::seconds(30));

 private:
  // Reads more into buffer_; false at the close, an error or the timeout.
  bool Fill(std::chrono::seconds timeout);
  // A line (without CRLF) from buffer_, filling it as needed.
  std::optional<std::string> Line(std::chrono::seconds timeout);

  int fd_ = -1;
  std::string buffer_;
};

// "<hex size>\r\n<data>\r\n".
std::string Chunk(std::string_view data);

}  // namespace wentwrong::testing
