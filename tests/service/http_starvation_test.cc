// HTTP under abuse, over real sockets against a Server on free ports: slow
// headers and bodies are cut at their deadlines, oversized headers are
// refused, refused dashboard watchers give their worker back, and the
// probes answer throughout (on their own port with --health-address).
// No assertion on time: each probe gets a generous client timeout that a
// starved server does not meet.
#include <atomic>
#include <chrono>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "service/server.h"
#include "tests/service/raw_http.h"
#include "tests/service/server_test_util.h"
#include "tests/service/test_models.h"

// Last: the <resolv.h> it includes defines _res, which Eigen uses.
#include <httplib.h>

namespace wentwrong::testing {
namespace {

using ::testing::HasSubstr;

// Connections that send a request's headers one line at a time, a line
// every 200 ms, for up to two minutes or until the server closes them.
class SlowHeaders {
 public:
  SlowHeaders(int port, int connections) {
    for (int i = 0; i < connections; ++i) {
      threads_.emplace_back([this, port] {
        RawHttp http(port);
        if (!http.connected() ||
            !http.Send("GET /healthz HTTP/1.1\r\nHost: test\r\n")) {
          return;
        }
        for (int line = 0; line < 600 && !stop_.load(); ++line) {
          if (!http.Send("X-Slow: 1\r\n")) break;
          if (line == 2) ++trickling_;
          std::this_thread::sleep_for(std::chrono::milliseconds(200));
        }
      });
    }
  }
  ~SlowHeaders() {
    stop_.store(true);
    for (std::thread& thread : threads_) thread.join();
  }
  // Waits until every connection has sent a few lines (is connected and
  // holds or waits for a worker).
  void WaitTrickling(int connections) {
    for (int i = 0; i < 10000 && trickling_.load() < connections; ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
  }

 private:
  std::atomic<bool> stop_{false};
  std::atomic<int> trickling_{0};
  std::vector<std::thread> threads_;
};

httplib::Result Probe(int port, const std::string& path) {
  httplib::Client client("127.0.0.1", port);
  client.set_connection_timeout(30, 0);
  client.set_read_timeout(30, 0);
  return client.Get(path);
}

class HttpStarvationTest : public ::testing::Test {
 protected:
  void Start(service::ServerOptions options) {
    TcpServer started = StartHttpServer(std::move(options));
    server_ = std::move(started.server);
    ports_ = started.ports;
  }
  // Two HTTP workers: --threads 1 and one dashboard watcher.
  static service::ServerOptions FewWorkers() {
    service::ServerOptions options = InProcessOptions();
    options.threads = 1;
    options.dashboard.max_watchers = 1;
    return options;
  }

  std::unique_ptr<service::Server> server_;
  service::Server::Ports ports_;
};

// Defect: connections sending their headers slowly held every worker
// for as long as they kept sending; /healthz got no answer.
TEST_F(HttpStarvationTest, SlowHeadersAreCutAndTheProbesAnswer) {
  service::ServerOptions options = FewWorkers();
  options.http_connection.header_timeout_s = 1;
  Start(options);
  SlowHeaders slow(ports_.http, 6);
  slow.WaitTrickling(6);
  for (const char* path : {"/healthz", "/readyz"}) {
    httplib::Result res = Probe(ports_.http, path);
    ASSERT_TRUE(res) << path << ": " << httplib::to_string(res.error());
    EXPECT_EQ(res->status, 200) << path;
  }
  // A slow client is told why it was cut.
  RawHttp http(ports_.http);
  ASSERT_TRUE(http.Send("GET /healthz HTTP/1.1\r\nHost: test\r\n"));
  std::optional<RawResponse> res = http.Read();
  ASSERT_TRUE(res.has_value());
  EXPECT_EQ(res->status, 408);
  EXPECT_THAT(res->body, HasSubstr("--http-header-timeout"));
}

// Defect: with connections waiting for a worker, an idle keep-alive
// connection was closed under its client, which could be sending its next
// request into it (a proxy without retries then failed a page's script).
// Now the answer given while others wait says `Connection: close`, and a
// request pipelined behind it is not taken.
TEST_F(HttpStarvationTest, AnAnswerGivenWhileOthersWaitClosesItsConnection) {
  Start(FewWorkers());
  // Both workers taken: one by headers that trickle in, one by a
  // connection that has sent nothing yet.
  SlowHeaders slow(ports_.http, 1);
  slow.WaitTrickling(1);
  RawHttp kept(ports_.http);
  ASSERT_TRUE(kept.connected());
  // The one that waits (connected and queued; the pause lets the listener
  // accept it behind the two).
  RawHttp waiting(ports_.http);
  ASSERT_TRUE(waiting.Send("GET /healthz HTTP/1.1\r\nHost: test\r\n\r\n"));
  std::this_thread::sleep_for(std::chrono::seconds(1));
  const std::string request = "GET /healthz HTTP/1.1\r\nHost: test\r\n\r\n";
  ASSERT_TRUE(kept.Send(request + request));
  std::optional<RawResponse> first = kept.Read();
  ASSERT_TRUE(first.has_value());
  EXPECT_EQ(first->status, 200);
  EXPECT_EQ(first->headers["connection"], "close");
  EXPECT_TRUE(kept.ClosedByServer());
  // The worker went to the one waiting.
  std::optional<RawResponse> served = waiting.Read();
  ASSERT_TRUE(served.has_value());
  EXPECT_EQ(served->status, 200);
}

// With --health-address the probes have workers of their own: they answer
// while every worker of --http-address is held (a long header deadline).
TEST_F(HttpStarvationTest, TheHealthPortAnswersWhileTheApiPortIsHeld) {
  service::ServerOptions options = FewWorkers();
  options.http_connection.header_timeout_s = 600;
  options.health_address = "127.0.0.1:0";
  Start(options);
  ASSERT_GT(ports_.health, 0);
  SlowHeaders slow(ports_.http, 4);
  slow.WaitTrickling(4);
  for (const char* path : {"/healthz", "/readyz"}) {
    httplib::Result res = Probe(ports_.health, path);
    ASSERT_TRUE(res) << path << ": " << httplib::to_string(res.error());
    EXPECT_EQ(res->status, 200) << path;
  }
  // Only the probes are served there.
  httplib::Result models = Probe(ports_.health, "/v1/models");
  ASSERT_TRUE(models);
  EXPECT_EQ(models->status, 404);
}

// Defect: a refused dashboard watcher's keep-alive connection held a
// worker until its idle timeout, so refusals queued behind each other.
TEST_F(HttpStarvationTest, RefusedWatchersGiveTheirWorkerBack) {
  Start(FewWorkers());
  auto stub = v1::AnomalyService::NewStub(server_->InProcessChannel());
  const Episode& episode = SampleEpisodes().episodes.at(0);
  const std::vector<v1::EpisodeRequest> requests = EpisodeStream(episode);
  grpc::ClientContext context;
  auto stream = stub->StreamEpisode(&context);
  ASSERT_TRUE(stream->Write(requests[0]));
  for (int i = 0; i < 5000 && server_->feed().Active().empty(); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  ASSERT_EQ(server_->feed().Active().size(), 1u);
  const std::string events = "GET /v1/episodes/" + episode.info.id() +
                             "/events HTTP/1.1\r\nHost: test\r\n\r\n";
  // The one watcher allowed holds a worker.
  RawHttp watcher(ports_.http);
  ASSERT_TRUE(watcher.Send(events));
  for (int i = 0; i < 5000 && server_->feed().watchers() == 0; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  ASSERT_EQ(server_->feed().watchers(), 1u);
  // Twelve more at once, kept alive by their clients: each is refused
  // and closed, leaving the worker to the next.
  std::vector<std::unique_ptr<RawHttp>> refused;
  for (int i = 0; i < 12; ++i) {
    refused.push_back(std::make_unique<RawHttp>(ports_.http));
    ASSERT_TRUE(refused.back()->Send(events));
  }
  for (auto& http : refused) {
    std::optional<RawResponse> res = http->Read(std::chrono::seconds(20));
    ASSERT_TRUE(res.has_value());
    EXPECT_EQ(res->status, 429);
    EXPECT_EQ(res->headers["connection"], "close");
  }
  httplib::Result health = Probe(ports_.http, "/healthz");
  ASSERT_TRUE(health) << httplib::to_string(health.error());
  EXPECT_EQ(health->status, 200);
  context.TryCancel();
  (void)stream->Finish();
}

// Defect: the number of headers was not limited. The request line and
// headers together are bounded in bytes (431).
TEST_F(HttpStarvationTest, HeadersOverTheLimitAre431) {
  service::ServerOptions options = InProcessOptions();
  options.http_connection.max_header_bytes = 8192;
  Start(options);
  std::string many = "GET /healthz HTTP/1.1\r\nHost: test\r\n";
  for (int i = 0; i < 4000; ++i) many += "X-A: b\r\n";
  RawHttp http(ports_.http);
  ASSERT_TRUE(http.Send(many + "\r\n"));
  std::optional<RawResponse> res = http.Read();
  ASSERT_TRUE(res.has_value());
  EXPECT_EQ(res->status, 431);
  EXPECT_THAT(res->body, HasSubstr("8192 bytes (--http-max-header-bytes)"));
  EXPECT_TRUE(http.ClosedByServer());
  // Within the limit all is well.
  httplib::Result health = Probe(ports_.http, "/healthz");
  ASSERT_TRUE(health);
  EXPECT_EQ(health->status, 200);
}

// Defect: a body could take as long as its client liked, a byte at a time.
TEST_F(HttpStarvationTest, ASlowBodyIsCutAtItsDeadline) {
  service::ServerOptions options = InProcessOptions();
  options.http_connection.body_timeout_s = 1;
  Start(options);
  RawHttp http(ports_.http);
  ASSERT_TRUE(http.Send(
      "POST /v1/identify HTTP/1.1\r\nHost: test\r\n"
      "Content-Type: application/json\r\nContent-Length: 100000\r\n\r\n{"));
  for (int i = 0; i < 600 && !http.Readable() && http.Send(" "); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
  }
  std::optional<RawResponse> res = http.Read();
  ASSERT_TRUE(res.has_value());
  EXPECT_EQ(res->status, 408);
  EXPECT_THAT(res->body, HasSubstr("--http-body-timeout"));
}

}  // namespace
}  // namespace wentwrong::testing
