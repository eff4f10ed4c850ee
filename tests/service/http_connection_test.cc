// The HTTP connection loop alone (service/http_connection.h), under a bare
// httplib server on a free loopback port, over raw sockets: keep-alive,
// pipelining, the header deadline and byte limit, the body's wire limit,
// several byte ranges dropped, and a close after a refused body. Small
// and without the service, so that it runs quickly under ASan.
#include <atomic>
#include <chrono>
#include <memory>
#include <string>
#include <thread>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "service/http_connection.h"
#include "tests/service/raw_http.h"

// Last: the <resolv.h> it includes defines _res.
#include <httplib.h>

namespace wentwrong::testing {
namespace {

using service::CurrentReadTrouble;
using service::ReadTrouble;

class HttpConnectionTest : public ::testing::Test {
 protected:
  void Start(const service::HttpConnectionOptions& options) {
    server_ = service::NewHttpServer(options, 2, "", "", "");
    server_->Get("/ok", [](const httplib::Request&, httplib::Response& res) {
      res.set_content("ok", "text/plain");
    });
    // Reads the whole body, however large: only the connection bounds it.
    server_->Post("/body", [](const httplib::Request&, httplib::Response& res,
                              const httplib::ContentReader& content) {
      size_t bytes = 0;
      const bool read = content([&](const char*, size_t size) {
        bytes += size;
        return true;
      });
      if (!read) {
        res.status =
            CurrentReadTrouble() == ReadTrouble::kBodyTooLarge ? 413 : 400;
        service::CloseAfterResponse(res, /*body_unread=*/true);
        return;
      }
      res.set_content(std::to_string(bytes), "text/plain");
    });
    server_->set_error_handler(
        [](const httplib::Request&, httplib::Response& res) {
          if (CurrentReadTrouble() == ReadTrouble::kHeaderTimeout) {
            res.status = 408;
          } else if (CurrentReadTrouble() == ReadTrouble::kHeaderTooLarge) {
            res.status = 431;
          }
        });
    port_ = server_->bind_to_any_port("127.0.0.1");
    ASSERT_GT(port_, 0);
    thread_ = std::thread([this] { server_->listen_after_bind(); });
    for (int i = 0; i < 5000 && !server_->is_running(); ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
  }
  void TearDown() override {
    if (server_ != nullptr) server_->stop();
    if (thread_.joinable()) thread_.join();
  }

  std::unique_ptr<httplib::Server> server_;
  std::thread thread_;
  int port_ = 0;
};

constexpr char kGet[] = "GET /ok HTTP/1.1\r\nHost: test\r\n\r\n";

TEST_F(HttpConnectionTest, KeepsAliveAndAnswersPipelinedRequests) {
  Start({});
  RawHttp http(port_);
  ASSERT_TRUE(http.connected());
  for (int i = 0; i < 10; ++i) {
    ASSERT_TRUE(http.Send(kGet));
    std::optional<RawResponse> res = http.Read();
    ASSERT_TRUE(res.has_value()) << i;
    EXPECT_EQ(res->status, 200);
    EXPECT_EQ(res->body, "ok");
  }
  ASSERT_TRUE(http.Send(std::string(kGet) + kGet + kGet));
  for (int i = 0; i < 3; ++i) {
    std::optional<RawResponse> res = http.Read();
    ASSERT_TRUE(res.has_value()) << i;
    EXPECT_EQ(res->body, "ok");
  }
}

TEST_F(HttpConnectionTest, TheRequestCountClosesTheConnection) {
  service::HttpConnectionOptions options;
  options.keepalive_max_requests = 3;
  Start(options);
  RawHttp http(port_);
  for (int i = 0; i < 3; ++i) {
    ASSERT_TRUE(http.Send(kGet));
    std::optional<RawResponse> res = http.Read();
    ASSERT_TRUE(res.has_value()) << i;
    EXPECT_EQ(res->headers["connection"], i == 2 ? "close" : "") << i;
  }
  EXPECT_TRUE(http.ClosedByServer());
}

TEST_F(HttpConnectionTest, SlowHeadersGet408) {
  service::HttpConnectionOptions options;
  options.header_timeout_s = 0.5;
  Start(options);
  RawHttp http(port_);
  ASSERT_TRUE(http.Send("GET /ok HTTP/1.1\r\n"));
  for (int i = 0; i < 300 && !http.Readable() && http.Send("X-A: b\r\n"); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  std::optional<RawResponse> res = http.Read();
  ASSERT_TRUE(res.has_value());
  EXPECT_EQ(res->status, 408);
  EXPECT_TRUE(http.ClosedByServer());
}

TEST_F(HttpConnectionTest, HeadersOverTheByteLimitGet431) {
  service::HttpConnectionOptions options;
  options.max_header_bytes = 4096;
  Start(options);
  RawHttp http(port_);
  // One line far over the limit, never ended: httplib's line reader
  // would keep all of it.
  ASSERT_TRUE(
      http.Send("GET /ok HTTP/1.1\r\nX-Long: " + std::string(1 << 20, 'a')));
  std::optional<RawResponse> res = http.Read();
  ASSERT_TRUE(res.has_value());
  EXPECT_EQ(res->status, 431);
}

TEST_F(HttpConnectionTest, AChunkedBodyIsCutAtTheWireLimit) {
  service::HttpConnectionOptions options;
  options.max_body_wire_bytes = 100 * 1024;
  Start(options);
  RawHttp http(port_);
  ASSERT_TRUE(
      http.Send("POST /body HTTP/1.1\r\nHost: test\r\nTransfer-Encoding: "
                "chunked\r\n\r\n"));
  const std::string piece(8 * 1024, 'x');
  for (int i = 0; i < 64 && http.Send(Chunk(piece)); ++i) {
  }
  std::optional<RawResponse> res = http.Read();
  ASSERT_TRUE(res.has_value());
  EXPECT_EQ(res->status, 413);
  EXPECT_TRUE(http.ClosedByServer());
  // Within the limit it is read whole.
  RawHttp ok(port_);
  ASSERT_TRUE(
      ok.Send("POST /body HTTP/1.1\r\nHost: test\r\nTransfer-Encoding: "
              "chunked\r\n\r\n" +
              Chunk(piece) + Chunk(piece) + "0\r\n\r\n"));
  std::optional<RawResponse> read = ok.Read();
  ASSERT_TRUE(read.has_value());
  EXPECT_EQ(read->status, 200);
  EXPECT_EQ(read->body, std::to_string(2 * piece.size()));
}

TEST_F(HttpConnectionTest, SeveralRangesAreDropped) {
  Start({});
  RawHttp http(port_);
  std::string ranges = "bytes=0-0";
  for (int i = 0; i < 500; ++i) ranges += ",0-1";
  ASSERT_TRUE(http.Send("GET /ok HTTP/1.1\r\nHost: test\r\nRange: " + ranges +
                        "\r\n\r\n"));
  std::optional<RawResponse> res = http.Read();
  ASSERT_TRUE(res.has_value());
  EXPECT_EQ(res->status, 200);
  EXPECT_EQ(res->body, "ok");
}

}  // namespace
}  // namespace wentwrong::testing
