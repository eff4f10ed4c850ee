// TLS and mutual TLS on gRPC and HTTP, on certificates the test makes: a
// client trusting the test CA gets through, plaintext does not; with a
// client CA, no client certificate and one of another CA are refused in
// the handshake, the CA's own is taken; tokens ride on top.
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <string>

#include "clients/cpp/episode_client.h"
#include "gmock/gmock.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "tests/service/security_test_certs.h"
#include "tests/service/server_test_util.h"

// Last: the <resolv.h> it includes defines _res, which Eigen uses.
#include <httplib.h>

namespace wentwrong::testing {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

class SecurityTlsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("wentwrong_security_tls_" + std::to_string(getpid()));
    fs::remove_all(dir_);
    pki_ = WriteTestPki(dir_);
  }
  void TearDown() override {
    if (server_ != nullptr) server_->Shutdown();
    fs::remove_all(dir_);
  }

  // Starts a TLS server (mutual when `client_ca`); false when it failed.
  bool StartServer(bool client_ca, const std::string& tokens = "") {
    service::ServerOptions options = InProcessOptions();
    options.grpc_address = "127.0.0.1:0";
    options.http_address = "127.0.0.1:0";
    options.tls_cert = pki_.server_cert;
    options.tls_key = pki_.server_key;
    if (client_ca) options.tls_client_ca = pki_.ca;
    if (!tokens.empty()) {
      WriteText(dir_ / "tokens", tokens);
      options.tokens_file = dir_ / "tokens";
    }
    server_ = std::make_unique<service::Server>(options);
    absl::StatusOr<service::Server::Ports> ports = server_->Start();
    EXPECT_TRUE(ports.ok()) << ports.status();
    if (!ports.ok()) return false;
    ports_ = *ports;
    return true;
  }

  std::string Target() const {
    return "127.0.0.1:" + std::to_string(ports_.grpc);
  }

  // ListModels over a channel with `security` (the server's name is
  // localhost, which its certificate carries).
  grpc::Status ListModels(client::ChannelSecurity security) {
    if (security.tls()) security.tls_server_name = "localhost";
    absl::StatusOr<std::shared_ptr<grpc::Channel>> channel =
        client::MakeChannel(Target(), security);
    EXPECT_TRUE(channel.ok()) << channel.status();
    if (!channel.ok()) return grpc::Status(grpc::StatusCode::INTERNAL, "");
    auto stub = v1::AnomalyService::NewStub(*channel);
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() +
                         std::chrono::seconds(10));
    v1::ListModelsResponse response;
    return stub->ListModels(&context, v1::ListModelsRequest(), &response);
  }

  client::ChannelSecurity Trusting() const {
    client::ChannelSecurity security;
    security.tls_ca = pki_.ca.string();
    return security;
  }

  std::unique_ptr<httplib::SSLClient> Https(bool client_cert,
                                            bool other_ca = false) const {
    std::unique_ptr<httplib::SSLClient> https =
        client_cert
            ? std::make_unique<httplib::SSLClient>(
                  "127.0.0.1", ports_.http,
                  (other_ca ? pki_.other_client_cert : pki_.client_cert)
                      .string(),
                  (other_ca ? pki_.other_client_key : pki_.client_key).string())
            : std::make_unique<httplib::SSLClient>("127.0.0.1", ports_.http);
    https->set_ca_cert_path(pki_.ca.c_str());
    https->enable_server_certificate_verification(true);
    https->set_connection_timeout(10);
    return https;
  }

  fs::path dir_;
  TestPki pki_;
  std::unique_ptr<service::Server> server_;
  service::Server::Ports ports_;
};

TEST_F(SecurityTlsTest, GrpcOverTlsWorksAndPlaintextToItFails) {
  ASSERT_TRUE(StartServer(/*client_ca=*/false));
  grpc::Status tls = ListModels(Trusting());
  EXPECT_TRUE(tls.ok()) << tls.error_message();
  grpc::Status plaintext = ListModels(client::ChannelSecurity());
  EXPECT_EQ(plaintext.error_code(), grpc::StatusCode::UNAVAILABLE)
      << plaintext.error_message();
  // A client that does not trust the server's CA refuses it.
  client::ChannelSecurity distrusting;
  distrusting.tls_ca = pki_.other_ca.string();
  EXPECT_EQ(ListModels(distrusting).error_code(),
            grpc::StatusCode::UNAVAILABLE);
}

TEST_F(SecurityTlsTest, HttpsWorksAndPlaintextToItFails) {
  ASSERT_TRUE(StartServer(/*client_ca=*/false));
  httplib::Result res = Https(/*client_cert=*/false)->Get("/v1/models");
  ASSERT_TRUE(res) << httplib::to_string(res.error());
  EXPECT_EQ(res->status, 200);
  EXPECT_THAT(res->body, HasSubstr("modelSets"));
  httplib::Client plaintext("127.0.0.1", ports_.http);
  plaintext.set_connection_timeout(10);
  httplib::Result plain = plaintext.Get("/v1/models");
  EXPECT_TRUE(!plain || plain->status != 200);
}

TEST_F(SecurityTlsTest, MutualTlsOnGrpcTakesOnlyTheClientCasCertificates) {
  ASSERT_TRUE(StartServer(/*client_ca=*/true));
  EXPECT_EQ(ListModels(Trusting()).error_code(), grpc::StatusCode::UNAVAILABLE);
  client::ChannelSecurity other = Trusting();
  other.tls_cert = pki_.other_client_cert.string();
  other.tls_key = pki_.other_client_key.string();
  EXPECT_EQ(ListModels(other).error_code(), grpc::StatusCode::UNAVAILABLE);
  client::ChannelSecurity mine = Trusting();
  mine.tls_cert = pki_.client_cert.string();
  mine.tls_key = pki_.client_key.string();
  grpc::Status ok = ListModels(mine);
  EXPECT_TRUE(ok.ok()) << ok.error_message();
}

TEST_F(SecurityTlsTest, MutualTlsOnHttpTakesOnlyTheClientCasCertificates) {
  ASSERT_TRUE(StartServer(/*client_ca=*/true));
  httplib::Result none = Https(/*client_cert=*/false)->Get("/v1/models");
  EXPECT_FALSE(none) << none->status;
  httplib::Result other =
      Https(/*client_cert=*/true, /*other_ca=*/true)->Get("/v1/models");
  EXPECT_FALSE(other) << other->status;
  httplib::Result mine = Https(/*client_cert=*/true)->Get("/v1/models");
  ASSERT_TRUE(mine) << httplib::to_string(mine.error());
  EXPECT_EQ(mine->status, 200);
  // The health probes too are behind the handshake.
  httplib::Result health = Https(/*client_cert=*/true)->Get("/healthz");
  ASSERT_TRUE(health);
  EXPECT_EQ(health->status, 200);
}

TEST_F(SecurityTlsTest, TokensAreCheckedOverMutualTls) {
  ASSERT_TRUE(
      StartServer(/*client_ca=*/true, "reader read-secret-0123456789 read\n"));
  client::ChannelSecurity security = Trusting();
  security.tls_cert = pki_.client_cert.string();
  security.tls_key = pki_.client_key.string();
  grpc::Status without = ListModels(security);
  EXPECT_EQ(without.error_code(), grpc::StatusCode::UNAUTHENTICATED);
  security.token = "read-secret-0123456789";
  grpc::Status with = ListModels(security);
  EXPECT_TRUE(with.ok()) << with.error_message();

  std::unique_ptr<httplib::SSLClient> https = Https(/*client_cert=*/true);
  httplib::Result refused = https->Get("/v1/models");
  ASSERT_TRUE(refused);
  EXPECT_EQ(refused->status, 401);
  https->set_bearer_token_auth("read-secret-0123456789");
  httplib::Result taken = https->Get("/v1/models");
  ASSERT_TRUE(taken);
  EXPECT_EQ(taken->status, 200);
}

TEST_F(SecurityTlsTest, BadFilesAreRefusedNamingThem) {
  service::ServerOptions options = InProcessOptions();
  options.tls_cert = pki_.server_cert;
  options.tls_key = pki_.client_key;
  service::Server mismatched(options);
  absl::StatusOr<service::Server::Ports> ports = mismatched.Start();
  ASSERT_FALSE(ports.ok());
  EXPECT_TRUE(absl::IsInvalidArgument(ports.status()));
  EXPECT_THAT(ports.status().message(),
              HasSubstr("--tls-key " + pki_.client_key.string() +
                        ": is not the key of the certificate"));

  options.tls_key.clear();
  service::Server half(options);
  ports = half.Start();
  ASSERT_FALSE(ports.ok());
  EXPECT_THAT(ports.status().message(),
              HasSubstr("--tls-cert needs --tls-key"));
}

}  // namespace
}  // namespace wentwrong::testing
