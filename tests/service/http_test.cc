// The HTTP endpoints of a Server on a free port, with httplib's client.
#include <memory>
#include <string>

#include "gmock/gmock.h"
#include "google/protobuf/util/json_util.h"
#include "google/protobuf/util/message_differencer.h"
#include "gtest/gtest.h"
#include "service/server.h"
#include "tests/service/server_test_util.h"
#include "tests/service/test_models.h"

// Last: the <resolv.h> it includes defines _res, which Eigen uses.
#include <httplib.h>

namespace wentwrong::testing {
namespace {

using ::testing::HasSubstr;
using ::testing::StartsWith;

class HttpTest : public ::testing::Test {
 protected:
  void Start(service::ServerOptions options) {
    options.http_address = "127.0.0.1:0";
    server_ = std::make_unique<service::Server>(options);
    absl::StatusOr<service::Server::Ports> ports = server_->Start();
    ASSERT_TRUE(ports.ok()) << ports.status();
    ASSERT_GT(ports->http, 0);
    client_ = std::make_unique<httplib::Client>("127.0.0.1", ports->http);
    stub_ = v1::AnomalyService::NewStub(server_->InProcessChannel());
  }
  void SetUp() override { Start(InProcessOptions()); }

  std::string IdentifyJson(const Episode& episode) {
    std::string json;
    EXPECT_TRUE(google::protobuf::util::MessageToJsonString(
                    EpisodeIdentifyRequest(episode), &json)
                    .ok());
    return json;
  }

  std::unique_ptr<service::Server> server_;
  std::unique_ptr<httplib::Client> client_;
  std::unique_ptr<v1::AnomalyService::Stub> stub_;
};

TEST_F(HttpTest, HealthzAndReadyz) {
  httplib::Result health = client_->Get("/healthz");
  ASSERT_TRUE(health);
  EXPECT_EQ(health->status, 200);
  httplib::Result ready = client_->Get("/readyz");
  ASSERT_TRUE(ready);
  EXPECT_EQ(ready->status, 200);
}

TEST_F(HttpTest, ReadyzIs503WithoutTheDefaultModelSet) {
  service::ServerOptions options = InProcessOptions();
  options.model_set = "absent";
  Start(options);
  httplib::Result ready = client_->Get("/readyz");
  ASSERT_TRUE(ready);
  EXPECT_EQ(ready->status, 503);
  EXPECT_THAT(ready->body, HasSubstr("default model set is not loaded"));
  httplib::Result health = client_->Get("/healthz");
  ASSERT_TRUE(health);
  EXPECT_EQ(health->status, 200);
}

TEST_F(HttpTest, IdentifyEqualsGrpcIdentify) {
  const Episode& episode = SampleEpisodes().episodes.at(2);
  httplib::Result res =
      client_->Post("/v1/identify", IdentifyJson(episode), "application/json");
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200) << res->body;
  EXPECT_THAT(res->get_header_value("Content-Type"),
              StartsWith("application/json"));
  v1::IdentifyResponse over_http;
  ASSERT_TRUE(
      google::protobuf::util::JsonStringToMessage(res->body, &over_http).ok());

  grpc::ClientContext context;
  v1::IdentifyResponse over_grpc;
  ASSERT_TRUE(
      stub_->Identify(&context, EpisodeIdentifyRequest(episode), &over_grpc)
          .ok());
  EXPECT_TRUE(
      google::protobuf::util::MessageDifferencer::Equals(over_http, over_grpc));
  EXPECT_FALSE(over_http.identifications().empty());
}

TEST_F(HttpTest, BadJsonIs400WithACode) {
  httplib::Result res =
      client_->Post("/v1/identify", "{\"start\": [", "application/json");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 400);
  EXPECT_THAT(res->body, HasSubstr("\"code\":\"INVALID_ARGUMENT\""));
  EXPECT_THAT(res->body, StartsWith("{\"error\":{\"code\":\"INVALID_ARGUMENT\","
                                    "\"message\":\"the body is not an "
                                    "IdentifyRequest"));
  EXPECT_THAT(res->body, ::testing::EndsWith("\"}}"));
  res = client_->Post("/v1/identify", "{\"no_such_field\": 1}",
                      "application/json");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 400);
}

TEST_F(HttpTest, SessionErrorsGetTheirHttpStatus) {
  v1::IdentifyRequest request =
      EpisodeIdentifyRequest(SampleEpisodes().episodes.at(0));
  request.mutable_start()->set_model_set("no-such-set");
  std::string json;
  ASSERT_TRUE(google::protobuf::util::MessageToJsonString(request, &json).ok());
  httplib::Result res = client_->Post("/v1/identify", json, "application/json");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 404);
  EXPECT_THAT(res->body, HasSubstr("\"code\":\"NOT_FOUND\""));
  EXPECT_THAT(res->body, HasSubstr("no-such-set"));
}

TEST_F(HttpTest, BodyOverTheLimitIs413) {
  service::ServerOptions options = InProcessOptions();
  options.max_message_bytes = 4096;
  Start(options);
  Episode first_steps = SampleEpisodes().episodes.at(0);
  first_steps.steps.resize(20);  // ~15 kB of JSON
  const std::string json = IdentifyJson(first_steps);
  ASSERT_GT(json.size(), 4096u);
  httplib::Result res = client_->Post("/v1/identify", json, "application/json");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 413);
  EXPECT_THAT(res->body, HasSubstr("--max-message-bytes"));
}

TEST_F(HttpTest, ModelsListsTheDefaultSet) {
  httplib::Result res = client_->Get("/v1/models");
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200);
  v1::ListModelsResponse models;
  ASSERT_TRUE(
      google::protobuf::util::JsonStringToMessage(res->body, &models).ok());
  ASSERT_EQ(models.model_sets_size(), 1);
  EXPECT_EQ(models.model_sets(0).name(), "default");
  EXPECT_TRUE(models.model_sets(0).is_default());
}

TEST_F(HttpTest, UnknownPathIs404) {
  httplib::Result res = client_->Get("/v1/nothing");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 404);
}

}  // namespace
}  // namespace wentwrong::testing
