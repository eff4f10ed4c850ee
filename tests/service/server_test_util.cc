#include "tests/service/server_test_util.h"

#include <cstdlib>
#include <filesystem>
#include <thread>

#include "gtest/gtest.h"
#include "tests/service/test_models.h"

namespace wentwrong::testing {

service::ServerOptions InProcessOptions() {
  service::ServerOptions options;
  options.grpc_address = "";
  options.http_address = "";
  options.models = TestModelRoot();
  options.model_set = "default";
  options.threads = 2;
  return options;
}

std::unique_ptr<service::Server> StartServer(
    const service::ServerOptions& options) {
  auto server = std::make_unique<service::Server>(options);
  absl::StatusOr<service::Server::Ports> ports = server->Start();
  EXPECT_TRUE(ports.ok()) << ports.status();
  if (!ports.ok()) return nullptr;
  return server;
}

namespace {

// `options` started, with its ports; the server null when it did not start.
TcpServer StartOnPorts(const service::ServerOptions& options) {
  TcpServer started;
  started.server = std::make_unique<service::Server>(options);
  absl::StatusOr<service::Server::Ports> ports = started.server->Start();
  EXPECT_TRUE(ports.ok()) << ports.status();
  if (ports.ok()) {
    started.ports = *ports;
  } else {
    started.server = nullptr;
  }
  return started;
}

}  // namespace

TcpServer StartTcpServer(service::ServerOptions options) {
  options.grpc_address = "127.0.0.1:0";
  TcpServer tcp = StartOnPorts(options);
  if (tcp.server != nullptr) {
    tcp.channel =
        grpc::CreateChannel("127.0.0.1:" + std::to_string(tcp.ports.grpc),
                            grpc::InsecureChannelCredentials());
  }
  return tcp;
}

TcpServer StartHttpServer(service::ServerOptions options) {
  options.http_address = "127.0.0.1:0";
  return StartOnPorts(options);
}

std::vector<v1::EpisodeRequest> EpisodeStream(const Episode& episode) {
  std::vector<v1::EpisodeRequest> requests;
  uint64_t seq = 1;
  v1::EpisodeRequest& start = requests.emplace_back();
  start.set_seq(seq++);
  start.mutable_start()->set_episode_id(episode.info.id());
  for (const v1::EpisodeStep& step : episode.steps) {
    v1::EpisodeRequest& request = requests.emplace_back();
    request.set_seq(seq++);
    *request.mutable_observation() = step.observation();
  }
  v1::EpisodeRequest& end = requests.emplace_back();
  end.set_seq(seq++);
  end.mutable_end();
  return requests;
}

v1::IdentifyRequest EpisodeIdentifyRequest(const Episode& episode) {
  v1::IdentifyRequest request;
  request.mutable_start()->set_episode_id(episode.info.id());
  for (const v1::EpisodeStep& step : episode.steps) {
    *request.add_observations() = step.observation();
  }
  return request;
}

StreamResult RunStream(v1::AnomalyService::Stub& stub,
                       const std::vector<v1::EpisodeRequest>& requests) {
  grpc::ClientContext context;
  auto stream = stub.StreamEpisode(&context);
  StreamResult result;
  std::thread reader([&] {
    v1::EpisodeResponse response;
    while (stream->Read(&response)) result.responses.push_back(response);
  });
  for (const v1::EpisodeRequest& request : requests) {
    if (!stream->Write(request)) break;  // the server ended the stream
  }
  stream->WritesDone();
  reader.join();
  result.status = stream->Finish();
  return result;
}

std::vector<v1::EpisodeResponse> OfKind(
    const std::vector<v1::EpisodeResponse>& responses,
    v1::EpisodeResponse::KindCase kind) {
  std::vector<v1::EpisodeResponse> out;
  for (const v1::EpisodeResponse& response : responses) {
    if (response.kind_case() == kind) out.push_back(response);
  }
  return out;
}

std::string ProgramPath(const std::string& name) {
  if (const char* dir = std::getenv("WENTWRONG_BIN_DIR")) {
    return (std::filesystem::path(dir) / name).string();
  }
  const std::filesystem::path self =
      std::filesystem::read_symlink("/proc/self/exe");
  return (self.parent_path().parent_path() / "bin" / name).string();
}

}  // namespace wentwrong::testing
