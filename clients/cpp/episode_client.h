// Streams one recorded episode to wentwrongd and collects every answer
// (service.proto, AnomalyService.StreamEpisode).
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "grpcpp/grpcpp.h"
#include "wentwrong/v1/service.grpc.pb.h"

namespace wentwrong::client {

struct StreamOptions {
  // Pace the stream by the recorded times: a request carrying a time (an
  // observation's t, a raw sample's or a plan event's t, a raw batch's last
  // sample's t) is written (t - t0) /
  // speed seconds after the first timed request, t0 being that request's time.
  // Default false: every request is written as soon as the previous one is.
  bool realtime = false;
  // The speed factor of realtime pacing (2: twice as fast). Must be > 0
  // and finite. Default 1.
  double speed = 1.0;
  // Deadline of the whole stream, seconds from the call; 0: none. When it
  // passes the stream ends with DEADLINE_EXCEEDED in EpisodeAnswers.status.
  // Default 0.
  double deadline_seconds = 0;
  // Keep every StepResult in EpisodeAnswers.steps. Default true; false keeps
  // only their count (a long episode's steps can take much memory).
  bool keep_steps = true;
};

// Everything the server answered on one stream, in the order it answered.
struct EpisodeAnswers {
  bool has_session = false;
  v1::SessionInfo session;
  // The StepResults (StreamOptions.keep_steps) and how many there were.
  std::vector<v1::StepResult> steps;
  uint64_t steps_answered = 0;
  // Identifications: the detection-time one (if any), then the one at End.
  std::vector<v1::Identification> identifications;
  // RequestError answers, each with the seq of the request it refused.
  std::vector<v1::EpisodeResponse> errors;
  // The highest seq answered; 0 when nothing was. (Requests after it were
  // not answered: a reconnect would resend from there.)
  uint64_t last_answered_seq = 0;
  // Requests the client wrote before the stream ended.
  uint64_t requests_written = 0;
  // The stream's final status: OK when the server closed it normally.
  grpc::Status status;

  // The Identification made at End (trigger TRIGGER_END), or null when
  // there is none (the stream ended early).
  const v1::Identification* final_identification() const;
  // The Identification made at the first detection, or null.
  const v1::Identification* detection_identification() const;
};

// Streams `requests` (EpisodeRequests of episode_requests.h, or any stream
// starting with Start) on one StreamEpisode call of `stub`, writing on a
// thread of its own while this thread reads, then half-closes and waits for
// the server to close. Returns the answers, including those that came
// before a stream that failed (the failure is in EpisodeAnswers.status).
// InvalidArgument, without calling the server, when `requests` is empty or
// does not start with Start, or when an option is out of range (naming
// it). `requests` is not modified and may be reused. Thread-safe: calls on
// one stub may run concurrently.
[[nodiscard]] absl::StatusOr<EpisodeAnswers> StreamEpisode(
    v1::AnomalyService::StubInterface& stub,
    const std::vector<v1::EpisodeRequest>& requests,
    const StreamOptions& options = {});

// The gRPC status as an absl::Status of the same code and message.
absl::Status ToAbslStatus(const grpc::Status& status);

// A channel to `target` (HOST:PORT) with the service's message size limit
// (`max_message_bytes`, the default of wentwrongd's --max-message-bytes)
// and no credentials (a wentwrongd serving plaintext without tokens).
std::shared_ptr<grpc::Channel> MakeChannel(const std::string& target,
                                           int max_message_bytes = 4 << 20);

// How a channel proves who it talks to and who it is (docs/security.md).
struct ChannelSecurity {
  // PEM file of the CA certificates the server's certificate is checked
  // against. Set (or tls_cert set): the channel speaks TLS. Default empty.
  std::string tls_ca;
  // The client's certificate chain and private key (PEM files), for a
  // server asking for client certificates (mutual TLS); both or neither.
  // Default empty.
  std::string tls_cert;
  std::string tls_key;
  // The name the server's certificate must carry, when it is not the
  // target's host (GRPC_SSL_TARGET_NAME_OVERRIDE_ARG). Default empty.
  std::string tls_server_name;
  // A bearer token sent on every call as `authorization: Bearer <token>`,
  // on TLS and plaintext channels alike (on plaintext anyone on the path
  // can read it). Default empty: none.
  std::string token;

  bool tls() const { return !tls_ca.empty() || !tls_cert.empty(); }
};

// The token in a file: its text without surrounding whitespace.
// InvalidArgument naming the file when it cannot be read, is empty or
// holds more than one line.
[[nodiscard]] absl::StatusOr<std::string> ReadTokenFile(
    const std::string& path);

// A channel to `target` with `security`'s TLS and token; `args` (message
// sizes are set from `max_message_bytes`) are kept. InvalidArgument naming
// the file when a PEM file cannot be read, or for tls_cert without tls_key.
[[nodiscard]] absl::StatusOr<std::shared_ptr<grpc::Channel>> MakeChannel(
    const std::string& target, const ChannelSecurity& security,
    int max_message_bytes = 4 << 20,
    grpc::ChannelArguments args = grpc::ChannelArguments());

}  // namespace wentwrong::client
