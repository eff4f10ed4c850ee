// Helpers of the server tests: servers on the test models, the request
// stream of an episode, and a client that streams it and collects answers.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "engine/data/dataset.h"
#include "grpcpp/grpcpp.h"
#include "service/server.h"
#include "service/server_options.h"
#include "wentwrong/v1/service.grpc.pb.h"

namespace wentwrong::testing {

// Options of an in-process-only server (no gRPC port, no HTTP) on
// TestModelRoot().
service::ServerOptions InProcessOptions();

// A started server; fails the test (and returns null) when it does not
// start.
std::unique_ptr<service::Server> StartServer(
    const service::ServerOptions& options);

// A server listening on a free loopback TCP port (options.grpc_address is
// replaced), the ports it listens on and an insecure channel to it; fails
// the test (server null) when it does not start.
struct TcpServer {
  std::unique_ptr<service::Server> server;
  service::Server::Ports ports;
  std::shared_ptr<grpc::Channel> channel;
};
TcpServer StartTcpServer(service::ServerOptions options);

// A server with HTTP on a free loopback port (options.http_address is
// replaced; no channel); fails the test (server null) when it does not
// start.
TcpServer StartHttpServer(service::ServerOptions options);

// Start (seq 1), one observation per step (seq 2, 3, ...), End.
std::vector<v1::EpisodeRequest> EpisodeStream(const Episode& episode);

// The IdentifyRequest of the same episode.
v1::IdentifyRequest EpisodeIdentifyRequest(const Episode& episode);

struct StreamResult {
  std::vector<v1::EpisodeResponse> responses;
  grpc::Status status;
};

// Writes `requests` (stopping early if the server ends the stream), then
// closes its side, while a second thread reads every answer; returns them
// with the final status.
StreamResult RunStream(v1::AnomalyService::Stub& stub,
                       const std::vector<v1::EpisodeRequest>& requests);

// The answers of one kind.
std::vector<v1::EpisodeResponse> OfKind(
    const std::vector<v1::EpisodeResponse>& responses,
    v1::EpisodeResponse::KindCase kind);

// The path of a program of this build: <build>/bin/<name>, beside the
// tests/ folder of this test binary (WENTWRONG_BIN_DIR overrides).
std::string ProgramPath(const std::string& name);

}  // namespace wentwrong::testing
