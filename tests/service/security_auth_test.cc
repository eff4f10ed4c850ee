// Bearer tokens end to end: every gRPC method and HTTP endpoint refuses a
// missing, an unknown and an unscoped token and takes the right one, the
// health probes and the dashboard's files need none, reflection is off, a
// rewritten tokens file is picked up (a broken one is not), and
// --metrics-address moves /metrics to a port of its own.
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "clients/cpp/episode_client.h"
#include "clients/cpp/load_generator.h"
#include "gmock/gmock.h"
#include "google/protobuf/util/json_util.h"
#include "grpcpp/generic/generic_stub.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "service/security/principal.h"
#include "tests/engine/data/test_episodes.h"
#include "tests/service/security_test_certs.h"
#include "tests/service/server_test_util.h"
#include "tests/service/test_models.h"

// Last: the <resolv.h> it includes defines _res, which Eigen uses.
#include <httplib.h>

namespace wentwrong::testing {
namespace {

namespace fs = std::filesystem;
using service::security::Scope;
using ::testing::HasSubstr;

constexpr char kStreamToken[] = "stream-secret-0123456789";
constexpr char kReadToken[] = "read-secret-0123456789";
constexpr char kMetricsToken[] = "metrics-secret-0123456789";
constexpr char kLabelToken[] = "label-secret-0123456789";
constexpr char kTokens[] =
    "# the tokens of the tests\n"
    "streamer stream-secret-0123456789  stream\n"
    "reader   read-secret-0123456789    read\n"
    "watcher  metrics-secret-0123456789 metrics\n"
    "labeller label-secret-0123456789   label\n";

struct Running {
  std::unique_ptr<service::Server> server;
  service::Server::Ports ports;
  std::unique_ptr<v1::AnomalyService::Stub> stub;
  std::shared_ptr<grpc::Channel> channel;
};

Running Start(service::ServerOptions options) {
  options.grpc_address = "127.0.0.1:0";
  options.http_address = "127.0.0.1:0";
  Running running;
  running.server = std::make_unique<service::Server>(options);
  absl::StatusOr<service::Server::Ports> ports = running.server->Start();
  EXPECT_TRUE(ports.ok()) << ports.status();
  if (!ports.ok()) return Running{};
  running.ports = *ports;
  running.channel =
      grpc::CreateChannel("127.0.0.1:" + std::to_string(ports->grpc),
                          grpc::InsecureChannelCredentials());
  running.stub = v1::AnomalyService::NewStub(running.channel);
  return running;
}

// The options of a server checking kTokens, with a dashboard folder.
service::ServerOptions TokenOptions(const fs::path& dir) {
  WriteText(dir / "tokens", kTokens);
  fs::create_directories(dir / "dashboard");
  WriteText(dir / "dashboard" / "index.html", "<html>page</html>\n");
  WriteText(dir / "dashboard" / "app.js", "// the page's code\n");
  service::ServerOptions options = InProcessOptions();
  options.tokens_file = dir / "tokens";
  options.dashboard_dir = dir / "dashboard";
  return options;
}

void Authorize(grpc::ClientContext& context,
               const std::optional<std::string>& header) {
  if (header.has_value()) context.AddMetadata("authorization", *header);
}

// One call of a gRPC method with `header` as its authorization metadata.
using GrpcCall = std::function<grpc::Status(
    v1::AnomalyService::Stub&, const std::optional<std::string>& header)>;

grpc::Status StreamOnce(v1::AnomalyService::Stub& stub,
                        const std::optional<std::string>& header) {
  grpc::ClientContext context;
  Authorize(context, header);
  auto stream = stub.StreamEpisode(&context);
  for (const v1::EpisodeRequest& request :
       EpisodeStream(SampleEpisodes().episodes.front())) {
    if (!stream->Write(request)) break;
  }
  stream->WritesDone();
  v1::EpisodeResponse response;
  while (stream->Read(&response)) {
  }
  return stream->Finish();
}

grpc::Status IdentifyOnce(v1::AnomalyService::Stub& stub,
                          const std::optional<std::string>& header) {
  grpc::ClientContext context;
  Authorize(context, header);
  v1::IdentifyResponse response;
  return stub.Identify(
      &context, EpisodeIdentifyRequest(SampleEpisodes().episodes.front()),
      &response);
}

grpc::Status ListModelsOnce(v1::AnomalyService::Stub& stub,
                            const std::optional<std::string>& header) {
  grpc::ClientContext context;
  Authorize(context, header);
  v1::ListModelsResponse response;
  return stub.ListModels(&context, v1::ListModelsRequest(), &response);
}

// A unary call of `method` by name with an empty request (a generic stub:
// the health and reflection services have no generated stub here).
grpc::Status GenericCall(const std::shared_ptr<grpc::Channel>& channel,
                         const std::string& method) {
  grpc::GenericStub generic(channel);
  grpc::CompletionQueue cq;
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() +
                       std::chrono::seconds(10));
  grpc::ByteBuffer request;
  grpc::Slice empty("");
  request = grpc::ByteBuffer(&empty, 1);
  auto call = generic.PrepareUnaryCall(&context, method, request, &cq);
  call->StartCall();
  grpc::ByteBuffer response;
  grpc::Status status;
  call->Finish(&response, &status, reinterpret_cast<void*>(1));
  void* tag = nullptr;
  bool ok = false;
  EXPECT_TRUE(cq.Next(&tag, &ok));
  cq.Shutdown();
  while (cq.Next(&tag, &ok)) {
  }
  return status;
}

struct Credential {
  const char* what;
  std::optional<std::string> header;
};

std::string Bearer(const char* token) { return std::string("Bearer ") + token; }

// The token that has every scope but `scope`'s (for the refusal) and the
// one that has it.
const char* TokenWithout(Scope scope) {
  return scope == Scope::kMetrics ? kStreamToken : kMetricsToken;
}
const char* TokenWith(Scope scope) {
  switch (scope) {
    case Scope::kStream:
      return kStreamToken;
    case Scope::kRead:
      return kReadToken;
    case Scope::kMetrics:
      return kMetricsToken;
    case Scope::kLabel:
      return kLabelToken;
  }
  return "";
}
const char* NameOf(const char* token) {
  return token == kStreamToken  ? "streamer"
         : token == kReadToken  ? "reader"
         : token == kLabelToken ? "labeller"
                                : "watcher";
}

class SecurityAuthTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = FreshDir();
    fs::create_directories(dir_);
    running_ = Start(TokenOptions(dir_));
    ASSERT_NE(running_.server, nullptr);
    http_ = std::make_unique<httplib::Client>("127.0.0.1", running_.ports.http);
  }
  void TearDown() override { fs::remove_all(dir_); }

  fs::path dir_;
  Running running_;
  std::unique_ptr<httplib::Client> http_;
};

TEST_F(SecurityAuthTest, EveryGrpcMethodChecksTheTokenAndItsScope) {
  const struct {
    const char* method;
    Scope scope;
    GrpcCall call;
  } methods[] = {
      {"StreamEpisode", Scope::kStream, StreamOnce},
      {"Identify", Scope::kStream, IdentifyOnce},
      {"ListModels", Scope::kRead, ListModelsOnce},
  };
  for (const auto& m : methods) {
    SCOPED_TRACE(m.method);
    grpc::Status none = m.call(*running_.stub, std::nullopt);
    EXPECT_EQ(none.error_code(), grpc::StatusCode::UNAUTHENTICATED);
    EXPECT_EQ(none.error_message(), "missing bearer token");
    grpc::Status unknown =
        m.call(*running_.stub, Bearer("not-a-token-of-the-file"));
    EXPECT_EQ(unknown.error_code(), grpc::StatusCode::UNAUTHENTICATED);
    EXPECT_EQ(unknown.error_message(), "unknown token");
    const char* other = TokenWithout(m.scope);
    grpc::Status unscoped = m.call(*running_.stub, Bearer(other));
    EXPECT_EQ(unscoped.error_code(), grpc::StatusCode::PERMISSION_DENIED);
    EXPECT_EQ(unscoped.error_message(),
              std::string("token '") + NameOf(other) + "' lacks scope '" +
                  service::security::ScopeName(m.scope) + "'");
    grpc::Status right = m.call(*running_.stub, Bearer(TokenWith(m.scope)));
    EXPECT_TRUE(right.ok()) << right.error_message();
  }
  const std::string metrics = running_.server->metrics().Serialize();
  EXPECT_THAT(metrics, HasSubstr("wentwrong_auth_refusals_total{code="
                                 "\"UNAUTHENTICATED\",transport=\"grpc\"} 6"));
  EXPECT_THAT(metrics,
              HasSubstr("wentwrong_auth_refusals_total{code="
                        "\"PERMISSION_DENIED\",transport=\"grpc\"} 3"));
}

TEST_F(SecurityAuthTest, EveryHttpEndpointChecksTheTokenAndItsScope) {
  std::string identify_body;
  ASSERT_TRUE(google::protobuf::util::MessageToJsonString(
                  EpisodeIdentifyRequest(SampleEpisodes().episodes.front()),
                  &identify_body)
                  .ok());
  const struct {
    const char* path;
    Scope scope;
    int ok_status;  // what the right token gets
  } endpoints[] = {
      {"/v1/identify", Scope::kStream, 200},
      {"/v1/models", Scope::kRead, 200},
      {"/v1/episodes", Scope::kRead, 200},
      {"/v1/identifications", Scope::kRead, 200},
      // No such episode: answered, past the check, with 404.
      {"/v1/episodes/no-such-episode/events", Scope::kRead, 404},
      {"/metrics", Scope::kMetrics, 200},
  };
  const auto call = [&](const char* path,
                        const std::optional<std::string>& header) {
    httplib::Headers headers;
    if (header.has_value()) headers.emplace("Authorization", *header);
    return std::string(path) == "/v1/identify"
               ? http_->Post(path, headers, identify_body, "application/json")
               : http_->Get(path, headers);
  };
  for (const auto& e : endpoints) {
    SCOPED_TRACE(e.path);
    httplib::Result none = call(e.path, std::nullopt);
    ASSERT_TRUE(none);
    EXPECT_EQ(none->status, 401);
    EXPECT_EQ(none->get_header_value("WWW-Authenticate"), "Bearer");
    EXPECT_EQ(none->body,
              "{\"error\":{\"code\":\"UNAUTHENTICATED\",\"message\":"
              "\"missing bearer token\"}}");
    httplib::Result unknown = call(e.path, Bearer("not-a-token-of-the-file"));
    ASSERT_TRUE(unknown);
    EXPECT_EQ(unknown->status, 401);
    EXPECT_EQ(unknown->get_header_value("WWW-Authenticate"), "Bearer");
    EXPECT_THAT(unknown->body, HasSubstr("\"message\":\"unknown token\""));
    const char* other = TokenWithout(e.scope);
    httplib::Result unscoped = call(e.path, Bearer(other));
    ASSERT_TRUE(unscoped);
    EXPECT_EQ(unscoped->status, 403);
    EXPECT_EQ(unscoped->body,
              std::string("{\"error\":{\"code\":\"PERMISSION_DENIED\","
                          "\"message\":\"token '") +
                  NameOf(other) + "' lacks scope '" +
                  service::security::ScopeName(e.scope) + "'\"}}");
    httplib::Result right = call(e.path, Bearer(TokenWith(e.scope)));
    ASSERT_TRUE(right);
    EXPECT_EQ(right->status, e.ok_status) << right->body;
  }
  const std::string metrics = running_.server->metrics().Serialize();
  EXPECT_THAT(metrics, HasSubstr("wentwrong_auth_refusals_total{code="
                                 "\"UNAUTHENTICATED\",transport=\"http\"} 12"));
}

TEST_F(SecurityAuthTest, HealthProbesAndThePagesFilesNeedNoToken) {
  for (const char* path :
       {"/healthz", "/readyz", "/", "/index.html", "/app.js"}) {
    httplib::Result res = http_->Get(path);
    ASSERT_TRUE(res) << path;
    EXPECT_EQ(res->status, 200) << path << ": " << res->body;
  }
  EXPECT_TRUE(
      GenericCall(running_.channel, "/grpc.health.v1.Health/Check").ok());
}

TEST_F(SecurityAuthTest, ReflectionIsNotServedWithTokens) {
  grpc::Status status = GenericCall(
      running_.channel,
      "/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo");
  EXPECT_EQ(status.error_code(), grpc::StatusCode::UNIMPLEMENTED)
      << status.error_message();
}

TEST_F(SecurityAuthTest, TheClientLibrarySendsItsTokenOnEveryCall) {
  client::ChannelSecurity security;
  security.token = kReadToken;
  absl::StatusOr<std::shared_ptr<grpc::Channel>> channel = client::MakeChannel(
      "127.0.0.1:" + std::to_string(running_.ports.grpc), security);
  ASSERT_TRUE(channel.ok()) << channel.status();
  auto stub = v1::AnomalyService::NewStub(*channel);
  EXPECT_TRUE(ListModelsOnce(*stub, std::nullopt).ok());
  // The reader token has no stream scope: the metadata is the token's.
  EXPECT_EQ(IdentifyOnce(*stub, std::nullopt).error_message(),
            "token 'reader' lacks scope 'stream'");
}

TEST_F(SecurityAuthTest, TheLoadGeneratorSendsItsTokenOnEveryStream) {
  client::LoadOptions options;
  options.robots = 4;
  options.rate_hz = 20;
  options.duration_seconds = 2;
  options.channels = 2;
  options.misbehave_fraction = 0.25;  // one misbehaving client
  const std::string target = "127.0.0.1:" + std::to_string(running_.ports.grpc);
  const std::vector<Episode>& episodes = SampleEpisodes().episodes;

  absl::StatusOr<client::LoadReport> refused =
      client::RunLoad(target, episodes, options);
  ASSERT_TRUE(refused.ok()) << refused.status();
  EXPECT_GT(refused->stream_errors, 0u);
  EXPECT_EQ(refused->observations_answered, 0u);

  options.security.token = kStreamToken;
  absl::StatusOr<client::LoadReport> taken =
      client::RunLoad(target, episodes, options);
  ASSERT_TRUE(taken.ok()) << taken.status();
  EXPECT_EQ(taken->unexpected(), 0u)
      << (taken->error_examples.empty() ? "" : taken->error_examples[0])
      << (taken->mix.unexpected_examples.empty()
              ? ""
              : taken->mix.unexpected_examples[0]);
  EXPECT_GT(taken->observations_answered, 0u);
  // The misbehaving client's streams got their own errors, not the token's.
  EXPECT_GT(taken->mix.misbehaved_total(), 0u);
}

// Waits (up to 30 s) until wentwrong_tokens_reloads_total{outcome} is
// `count`.
bool WaitForReloads(service::Server& server, const std::string& outcome,
                    int count) {
  const std::string series = "wentwrong_tokens_reloads_total{outcome=\"" +
                             outcome + "\"} " + std::to_string(count) + "\n";
  for (int i = 0; i < 3000; ++i) {
    if (server.metrics().Serialize().find(series) != std::string::npos) {
      return true;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return false;
}

TEST(SecurityReloadTest, ARewrittenFileServesItsTokensAndABrokenOneDoesNot) {
  const fs::path dir = FreshDir();
  fs::create_directories(dir);
  service::ServerOptions options = TokenOptions(dir);
  options.tokens_reload_every_s = 0.05;
  Running running = Start(options);
  ASSERT_NE(running.server, nullptr);
  const std::string old_token = Bearer(kReadToken);
  const std::string new_token = Bearer("fresh-secret-0123456789");
  ASSERT_TRUE(ListModelsOnce(*running.stub, old_token).ok());

  WriteText(dir / "tokens.new", "fresh fresh-secret-0123456789 read\n");
  fs::rename(dir / "tokens.new", dir / "tokens");
  ASSERT_TRUE(WaitForReloads(*running.server, "ok", 1));
  EXPECT_TRUE(ListModelsOnce(*running.stub, new_token).ok());
  grpc::Status old = ListModelsOnce(*running.stub, old_token);
  EXPECT_EQ(old.error_code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_EQ(old.error_message(), "unknown token");

  WriteText(dir / "tokens.new", "fresh fresh-secret-0123456789 read\noops\n");
  fs::rename(dir / "tokens.new", dir / "tokens");
  ASSERT_TRUE(WaitForReloads(*running.server, "error", 1));
  EXPECT_TRUE(ListModelsOnce(*running.stub, new_token).ok());
  fs::remove_all(dir);
}

TEST(SecurityMetricsPortTest, MetricsMoveToTheirOwnPort) {
  const fs::path dir = FreshDir();
  fs::create_directories(dir);
  service::ServerOptions options = TokenOptions(dir);
  options.metrics_address = "127.0.0.1:0";
  Running running = Start(options);
  ASSERT_NE(running.server, nullptr);
  ASSERT_GT(running.ports.metrics, 0);
  ASSERT_NE(running.ports.metrics, running.ports.http);
  httplib::Client metrics("127.0.0.1", running.ports.metrics);
  httplib::Client main("127.0.0.1", running.ports.http);
  const httplib::Headers token = {{"Authorization", Bearer(kMetricsToken)}};

  httplib::Result there = metrics.Get("/metrics", token);
  ASSERT_TRUE(there);
  EXPECT_EQ(there->status, 200);
  EXPECT_THAT(there->body, HasSubstr("wentwrong_active_sessions"));
  httplib::Result unauthenticated = metrics.Get("/metrics");
  ASSERT_TRUE(unauthenticated);
  EXPECT_EQ(unauthenticated->status, 401);
  // Nothing else on the metrics port, and no /metrics on the main one.
  httplib::Result models =
      metrics.Get("/v1/models", {{"Authorization", Bearer(kReadToken)}});
  ASSERT_TRUE(models);
  EXPECT_EQ(models->status, 404);
  httplib::Result gone = main.Get("/metrics", token);
  ASSERT_TRUE(gone);
  EXPECT_EQ(gone->status, 404);
  httplib::Result api =
      main.Get("/v1/models", {{"Authorization", Bearer(kReadToken)}});
  ASSERT_TRUE(api);
  EXPECT_EQ(api->status, 200);
  fs::remove_all(dir);
}

TEST(SecurityMetricsPortTest, WithoutTokensEveryoneIsAnonymous) {
  service::ServerOptions options = InProcessOptions();
  options.metrics_address = "127.0.0.1:0";
  Running running = Start(options);
  ASSERT_NE(running.server, nullptr);
  httplib::Client metrics("127.0.0.1", running.ports.metrics);
  httplib::Result res = metrics.Get("/metrics");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200);
  EXPECT_TRUE(ListModelsOnce(*running.stub, std::nullopt).ok());
  EXPECT_TRUE(IdentifyOnce(*running.stub, std::nullopt).ok());
  // Reflection is served without tokens (what the test above tells apart).
  EXPECT_NE(GenericCall(running.channel,
                        "/grpc.reflection.v1alpha.ServerReflection/"
                        "ServerReflectionInfo")
                .error_code(),
            grpc::StatusCode::UNIMPLEMENTED);
}

}  // namespace
}  // namespace wentwrong::testing
