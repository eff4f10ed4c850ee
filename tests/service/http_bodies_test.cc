// Request bodies over real sockets against a Server on a free port: every
// body is bounded by --max-message-bytes however it is framed, the token
// and the media type are checked before any of it is read, a body no
// handler reads is refused unread, and a refused body closes the
// connection.
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>

#include "absl/strings/str_format.h"
#include "gmock/gmock.h"
#include "google/protobuf/util/json_util.h"
#include "gtest/gtest.h"
#include "service/server.h"
#include "tests/service/raw_http.h"
#include "tests/service/server_test_util.h"
#include "tests/service/test_models.h"

// Last: the <resolv.h> it includes defines _res, which Eigen uses.
#include <httplib.h>

namespace wentwrong::testing {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

constexpr char kToken[] = "a-test-token-of-forty-characters-0123456";

std::string ChunkedIdentifyHead(const std::string& extra_headers = "") {
  return "POST /v1/identify HTTP/1.1\r\nHost: test\r\n"
         "Content-Type: application/json\r\n"
         "Transfer-Encoding: chunked\r\n" +
         extra_headers + "\r\n";
}

class HttpBodiesTest : public ::testing::Test {
 protected:
  void Start(service::ServerOptions options) {
    server_.reset();
    TcpServer started = StartHttpServer(std::move(options));
    server_ = std::move(started.server);
    port_ = started.ports.http;
  }
  std::string IdentifyJson() {
    std::string json;
    EXPECT_TRUE(
        google::protobuf::util::MessageToJsonString(
            EpisodeIdentifyRequest(SampleEpisodes().episodes.at(2)), &json)
            .ok());
    return json;
  }
  fs::path TempDir(const std::string& name) {
    const fs::path dir = fs::temp_directory_path() /
                         absl::StrFormat("http-bodies-test-%s-%d", name,
                                         static_cast<int>(getpid()));
    fs::remove_all(dir);
    fs::create_directories(dir);
    return dir;
  }

  std::unique_ptr<service::Server> server_;
  int port_ = 0;
};

// Defect: a chunked body was read whole, whatever its size. The answer
// must come once the limit is passed, before the body (which never ends
// here) is over, and the connection is closed.
TEST_F(HttpBodiesTest, AChunkedBodyOverTheLimitIs413BeforeItEnds) {
  service::ServerOptions options = InProcessOptions();
  options.max_message_bytes = 64 * 1024;
  Start(options);
  RawHttp http(port_);
  ASSERT_TRUE(http.connected());
  ASSERT_TRUE(http.Send(ChunkedIdentifyHead()));
  const std::string piece(16 * 1024, ' ');
  for (int i = 0; i < 64 && http.Send(Chunk(piece)); ++i) {
  }
  std::optional<RawResponse> res = http.Read();
  ASSERT_TRUE(res.has_value());
  EXPECT_EQ(res->status, 413);
  EXPECT_THAT(res->body, HasSubstr("RESOURCE_EXHAUSTED"));
  EXPECT_THAT(res->body, HasSubstr("65536 bytes (--max-message-bytes)"));
  EXPECT_EQ(res->headers["connection"], "close");
  EXPECT_TRUE(http.ClosedByServer());

  // A chunked body within the limit is identified as with Content-Length.
  options.max_message_bytes = 4 * 1024 * 1024;
  Start(options);
  const std::string json = IdentifyJson();
  RawHttp ok(port_);
  ASSERT_TRUE(ok.Send(ChunkedIdentifyHead()));
  for (size_t at = 0; at < json.size(); at += 1000) {
    ASSERT_TRUE(ok.Send(Chunk(json.substr(at, 1000))));
  }
  ASSERT_TRUE(ok.Send("0\r\n\r\n"));
  std::optional<RawResponse> identified = ok.Read();
  ASSERT_TRUE(identified.has_value());
  EXPECT_EQ(identified->status, 200) << identified->body;
  EXPECT_THAT(identified->body, HasSubstr("identification"));
}

// Defect: the token was checked after the whole body was read. Refused
// with 401 while the body has not been sent, framed either way, and with
// `Expect: 100-continue` before the client is told to send it.
TEST_F(HttpBodiesTest, TheTokenIsCheckedBeforeTheBodyIsRead) {
  const fs::path dir = TempDir("tokens");
  std::ofstream(dir / "tokens") << "robot " << kToken << " stream\n";
  service::ServerOptions options = InProcessOptions();
  options.tokens_file = dir / "tokens";
  Start(options);
  for (const std::string& head :
       {ChunkedIdentifyHead(),
        std::string("POST /v1/identify HTTP/1.1\r\nHost: test\r\n"
                    "Content-Type: application/json\r\n"
                    "Content-Length: 3000000\r\n\r\n"),
        ChunkedIdentifyHead("Expect: 100-continue\r\n")}) {
    RawHttp http(port_);
    ASSERT_TRUE(http.Send(head));
    if (head.find("Expect") == std::string::npos) {
      ASSERT_TRUE(http.Send(head.find("chunked") != std::string::npos
                                ? Chunk("{\"episode\":")
                                : "{\"episode\":"));
    }
    std::optional<RawResponse> res = http.Read();
    ASSERT_TRUE(res.has_value()) << head;
    EXPECT_EQ(res->status, 401) << head;
    EXPECT_EQ(res->headers["www-authenticate"], "Bearer") << head;
    EXPECT_THAT(res->body, HasSubstr("UNAUTHENTICATED")) << head;
    EXPECT_TRUE(http.ClosedByServer()) << head;
  }
  // With the token the same body is read and answered.
  httplib::Client client("127.0.0.1", port_);
  httplib::Result res = client.Post(
      "/v1/identify", {{"Authorization", std::string("Bearer ") + kToken}},
      IdentifyJson(), "application/json");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200) << res->body;
  server_.reset();
  fs::remove_all(dir);
}

// Defect: the documented curl example sent a form-encoded body, which
// httplib caps at 8192 bytes (answered 413, reworded as the 4 MiB limit).
// Only application/json is taken (charset UTF-8 allowed), others are 415.
TEST_F(HttpBodiesTest, OnlyJsonBodiesAreTaken) {
  Start(InProcessOptions());
  httplib::Client client("127.0.0.1", port_);
  const std::string json = IdentifyJson();
  ASSERT_GT(json.size(), 8192u);
  for (const char* type : {"application/x-www-form-urlencoded", "text/plain",
                           "application/json; charset=latin1",
                           "multipart/form-data; boundary=x"}) {
    httplib::Result res = client.Post("/v1/identify", json, type);
    ASSERT_TRUE(res) << type;
    EXPECT_EQ(res->status, 415) << type;
    EXPECT_THAT(res->body, HasSubstr("must be application/json")) << type;
  }
  httplib::Result small = client.Post("/v1/identify", "a=b", "text/plain");
  ASSERT_TRUE(small);
  EXPECT_EQ(small->status, 415);
  for (const char* type :
       {"application/json", "application/json; charset=utf-8",
        "Application/JSON ; Charset=\"UTF-8\""}) {
    httplib::Result res = client.Post("/v1/identify", json, type);
    ASSERT_TRUE(res) << type;
    EXPECT_EQ(res->status, 200) << type << ": " << res->body;
  }
}

// A POST needs its length said (httplib would read to the close), and
// the framings that could smuggle a second request are refused.
TEST_F(HttpBodiesTest, BodyFramingIsCheckedBeforeTheBody) {
  Start(InProcessOptions());
  const std::string head =
      "POST /v1/identify HTTP/1.1\r\nHost: test\r\n"
      "Content-Type: application/json\r\n";
  const std::pair<std::string, int> cases[] = {
      {head + "\r\n{}", 411},
      {head + "Content-Length: 5\r\nTransfer-Encoding: chunked\r\n\r\n", 400},
      {head + "Transfer-Encoding: gzip, chunked\r\n\r\n", 501},
      {head + "Content-Length: 12x\r\n\r\n", 400},
      {head + "Content-Length: 99999999999\r\n\r\n", 413},
  };
  for (const auto& [request, status] : cases) {
    RawHttp http(port_);
    ASSERT_TRUE(http.Send(request));
    std::optional<RawResponse> res = http.Read();
    ASSERT_TRUE(res.has_value()) << request;
    EXPECT_EQ(res->status, status) << request << res->body;
    EXPECT_TRUE(http.ClosedByServer()) << request;
  }
}

// Defect: a body sent to any other endpoint (a chunked POST, a GET with a
// Content-Length) was read whole, or left on the connection to be taken
// for the next request. It is refused unread and the connection closed.
TEST_F(HttpBodiesTest, BodiesNoEndpointReadsAreRefusedUnread) {
  Start(InProcessOptions());
  {
    RawHttp http(port_);
    ASSERT_TRUE(
        http.Send("POST /v1/elsewhere HTTP/1.1\r\nHost: test\r\n"
                  "Transfer-Encoding: chunked\r\n\r\n" +
                  Chunk(std::string(1000, 'x'))));
    std::optional<RawResponse> res = http.Read();
    ASSERT_TRUE(res.has_value());
    EXPECT_EQ(res->status, 404);
    EXPECT_THAT(res->body, HasSubstr("no such endpoint: POST /v1/elsewhere"));
    EXPECT_TRUE(http.ClosedByServer());
  }
  {
    // The body is a request of its own: it must not be answered.
    RawHttp http(port_);
    const std::string smuggled = "GET /v1/models HTTP/1.1\r\nHost: t\r\n\r\n";
    ASSERT_TRUE(http.Send(absl::StrFormat(
        "GET /healthz HTTP/1.1\r\nHost: test\r\nContent-Length: %d\r\n\r\n%s",
        smuggled.size(), smuggled)));
    std::optional<RawResponse> res = http.Read();
    ASSERT_TRUE(res.has_value());
    EXPECT_EQ(res->status, 400);
    EXPECT_THAT(res->body, HasSubstr("a GET request carries no body"));
    EXPECT_TRUE(http.ClosedByServer());
  }
}

// Defect: /index.html%00.js served index.html. A control character in a
// path is refused, on every endpoint.
TEST_F(HttpBodiesTest, BadPathsAndRangesOfThePageAreRefused) {
  const fs::path dir = TempDir("page");
  std::ofstream(dir / "index.html") << "<html>page</html>\n";
  service::ServerOptions options = InProcessOptions();
  options.dashboard_dir = dir;
  Start(options);
  httplib::Client client("127.0.0.1", port_);
  for (const char* path :
       {"/index.html%00.js", "/index.html%0a", "/%7f", "/healthz%00"}) {
    httplib::Result res = client.Get(path);
    ASSERT_TRUE(res) << path;
    EXPECT_EQ(res->status, 400) << path;
    EXPECT_THAT(res->body, HasSubstr("control character")) << path;
  }
  httplib::Result page = client.Get("/index.html");
  ASSERT_TRUE(page);
  EXPECT_EQ(page->status, 200);
  // Defect: each range of a Range header was a copy of the file in the
  // answer, built in memory. One range is served, several refused.
  std::string ranges = "bytes=0-";
  for (int i = 0; i < 2000; ++i) ranges += ",0-";
  httplib::Result many = client.Get("/index.html", {{"Range", ranges}});
  ASSERT_TRUE(many);
  EXPECT_EQ(many->status, 416);
  EXPECT_LT(many->body.size(), 1000u);
  httplib::Result one = client.Get("/index.html", {{"Range", "bytes=0-5"}});
  ASSERT_TRUE(one);
  EXPECT_EQ(one->status, 206);
  EXPECT_EQ(one->body, "<html>");
  server_.reset();
  fs::remove_all(dir);
}

}  // namespace
}  // namespace wentwrong::testing
