// Streams an episode that survives a broken stream: the client keeps what
// it has sent, and when the stream breaks (a replica died, a connection was
// reset, a drain told it UNAVAILABLE) it reconnects, to the next target in
// turn, and resends everything from Start with Start.options.resume
// (service.proto, Resume): the server replays the episode (sessions are
// deterministic) and answers only what the client has not seen. The
// caller sees exactly the answers of an uninterrupted run, each once.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "clients/cpp/episode_client.h"
#include "grpcpp/grpcpp.h"
#include "wentwrong/v1/service.grpc.pb.h"

namespace wentwrong::client {

// The trailer in which wentwrongd says how long to wait before retrying
// (gRPC's standard retry pushback; service/service_core.h,
// ServiceCore::kRetryPushbackKey), in milliseconds.
inline constexpr char kRetryPushbackKey[] = "grpc-retry-pushback-ms";

struct RetryOptions {
  // The servers, HOST:PORT each (replicas, or one load balancer). Attempt
  // k (1-based) goes to targets[(k - 1) % size]: a reconnect goes to the
  // next target, so to another replica when the first is gone. Required.
  std::vector<std::string> targets;
  // Most streams tried for one episode, the first included. Default 5.
  int max_attempts = 5;
  // The wait before the second attempt, seconds; each later wait is the
  // previous one times `multiplier`, at most `max_backoff_s`. Then it is
  // scaled by a random factor in [1 - jitter, 1 + jitter], and raised to
  // the server's retry pushback (kRetryPushbackKey) when the broken
  // attempt carried one; a negative or unreadable pushback means "do not
  // retry" (as in gRPC's retry policy). Defaults 0.2 s, 5 s, 2, 0.2
  // (+-20 %).
  double initial_backoff_s = 0.2;
  double max_backoff_s = 5;
  double multiplier = 2;
  double jitter = 0.2;
  // Per attempt: how long to wait for the target to accept a connection;
  // a target that refuses (or is in gRPC's transient failure) fails the
  // attempt at once with UNAVAILABLE. Default 5 s.
  double connect_timeout_s = 5;
  // Most requests kept for a resend. Past it the oldest written ones are
  // dropped, and a stream that breaks afterwards cannot be resumed: the
  // episode fails with the break's code and a message saying so. Default
  // 110,000: wentwrongd's --max-steps default (100,000) plus plan events.
  size_t max_kept_requests = 110'000;
  // Seed of the jitter; 0 (default): a random one.
  uint64_t seed = 0;
  // The message size limit of the channels (wentwrongd's
  // --max-message-bytes default).
  int max_message_bytes = 4 << 20;
  // Makes the channel to a target (once per target and stream), e.g. with
  // TLS and a token. Default null: MakeChannel(target, max_message_bytes),
  // plaintext. An error ends the episode with its code and message, not
  // retried.
  std::function<absl::StatusOr<std::shared_ptr<grpc::Channel>>(
      const std::string& target)>
      make_channel;
};

// Whether a stream that ended with `status` is retried (on the next
// target, with resume):
// - UNAVAILABLE: always (a refused or lost connection, a replica shutting
//   down or draining, a proxy without a replica);
// - INTERNAL and UNKNOWN: only when gRPC made them for a broken transport
//   (RST_STREAM, "Stream removed", "Socket closed", "Connection reset",
//   "Broken pipe", GOAWAY), never when the server ended the stream with
//   them (a server error replayed would fail again);
// - DEADLINE_EXCEEDED: not when the server ended an idle stream (message
//   "idle for ... (--idle-timeout)": the client stopped sending, and
//   resending would stall the same way) nor when the stream's own deadline
//   passed (StreamOptions.deadline_seconds covers every attempt); a
//   deadline a proxy imposed is retried;
// - every other code (a refused Start, a model version changed under a
//   resume: FAILED_PRECONDITION, too many sessions, CANCELLED): never.
bool IsRetryable(const grpc::Status& status);

// One stream of an episode.
struct StreamAttempt {
  std::string target;
  // How it ended; OK only for the last one, when the episode finished.
  grpc::Status status;
  // The seconds waited before it (0 for the first): the backoff with
  // jitter, or the server's retry pushback when larger.
  double wait_s = 0;
  // Answers it delivered (SessionInfo not counted).
  uint64_t answers = 0;
};

// A live episode: a robot sends requests as they happen, answers come to
// a callback, and broken streams are resumed behind the scenes. Send and
// Finish are called from one thread (or serialised by the caller);
// answers come on the stream's own thread.
class ResilientStream {
 public:
  // `answer` gets every answer once, in the order of an uninterrupted run:
  // SessionInfo (the first attempt's), then the steps, identifications
  // and request errors; `attempt` is the 1-based attempt that delivered
  // it. Called on the stream's thread, one call at a time; it must not
  // call Send or Finish (it may queue the answer elsewhere).
  using AnswerCallback =
      std::function<void(const v1::EpisodeResponse& answer, int attempt)>;

  // Starts connecting to options.targets[0]. InvalidArgument naming the
  // option when one is out of range (no targets, an empty one,
  // max_attempts < 1, a negative or non-finite backoff, multiplier < 1,
  // jitter outside 0..1, connect_timeout_s <= 0, max_kept_requests 0) or
  // deadline_s < 0. `deadline_s` > 0: the whole episode, every attempt
  // and wait included, must end within it (DEADLINE_EXCEEDED).
  [[nodiscard]] static absl::StatusOr<std::unique_ptr<ResilientStream>> Open(
      RetryOptions options, AnswerCallback answer, double deadline_s = 0);

  ResilientStream(const ResilientStream&) = delete;
  ResilientStream& operator=(const ResilientStream&) = delete;
  // Cancels the stream if Finish was not called, and waits for its thread.
  ~ResilientStream();

  // Queues `request` to be written and kept for a resend. The first must
  // be Start (InvalidArgument otherwise); FailedPrecondition after Finish,
  // Cancel or the server's end of the episode (after End); the episode's
  // final status (not OK) when it already failed for good.
  absl::Status Send(v1::EpisodeRequest request);

  struct Result {
    // OK when the server closed the episode normally; otherwise the last
    // attempt's status (the one not retried, or the last of max_attempts).
    grpc::Status status;
    std::vector<StreamAttempt> attempts;
    uint64_t answers = 0;           // delivered, SessionInfo not counted
    uint64_t requests_sent = 0;     // Send calls accepted
    uint64_t requests_written = 0;  // the most any one attempt wrote
  };
  // Blocks until the episode ended for good (Finish then returns at once)
  // or `until`; true when it ended. For a sender that paces itself.
  bool WaitUntilDone(std::chrono::steady_clock::time_point until);
  // Half-closes once every request is written (the server answers as if
  // End came when none was sent), waits until the episode ends (retrying
  // as needed) and returns how it went. Call once.
  Result Finish();

  // Ends the episode now: the running stream is cancelled, nothing is
  // retried, and Finish returns CANCELLED. Any thread.
  void Cancel();

 private:
  ResilientStream(RetryOptions options, AnswerCallback answer,
                  double deadline_s);
  void Run();
  // One stream to `target`; returns its status, with the retry pushback in
  // *pushback_ms (-1: none).
  grpc::Status Attempt(const std::string& target, int attempt,
                       int64_t* pushback_ms);
  // Writes the kept requests (`resumed_start`, when not null, instead of
  // the first), then new ones as they are sent, then half-closes once
  // Finish was called and everything is written; returns early when
  // *attempt_over (guarded by mu_) or cancelled.
  void WriteLoop(
      grpc::ClientReaderWriter<v1::EpisodeRequest, v1::EpisodeResponse>* stream,
      const v1::EpisodeRequest* resumed_start, const bool* attempt_over);
  // Drops written requests past options_.max_kept_requests.
  void Evict() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  absl::Status Connect(grpc::Channel& channel, const std::string& target);
  absl::StatusOr<std::shared_ptr<grpc::Channel>> ChannelFor(
      const std::string& target);
  double Backoff(int retry);      // the wait before retry 1, 2, ...
  bool SleepFor(double seconds);  // false when cancelled meanwhile

  const RetryOptions options_;
  const AnswerCallback answer_;
  const std::optional<std::chrono::system_clock::time_point> deadline_;
  std::mt19937_64 rng_;
  std::map<std::string, std::shared_ptr<grpc::Channel>> channels_;

  std::mutex mu_;
  std::condition_variable cv_;
  // Kept requests: kept_[i] is request number kept_base_ + i.
  std::deque<v1::EpisodeRequest> kept_ ABSL_GUARDED_BY(mu_);
  uint64_t kept_base_ ABSL_GUARDED_BY(mu_) = 0;
  uint64_t sent_ ABSL_GUARDED_BY(mu_) = 0;  // requests Send took
  // The most requests any attempt wrote, and the next one the running
  // attempt writes: older ones may be dropped once the bound is passed.
  uint64_t written_ ABSL_GUARDED_BY(mu_) = 0;
  uint64_t next_ ABSL_GUARDED_BY(mu_) = 0;
  bool finishing_ ABSL_GUARDED_BY(mu_) = false;  // Finish was called
  bool cancelled_ ABSL_GUARDED_BY(mu_) = false;
  bool done_ ABSL_GUARDED_BY(mu_) = false;
  grpc::ClientContext* context_ ABSL_GUARDED_BY(mu_) = nullptr;
  Result result_ ABSL_GUARDED_BY(mu_);
  // Written by the stream's reading thread; read by it, and under mu_ by
  // Attempt before the attempt's writer starts.
  bool have_session_ = false;
  std::string model_version_;
  uint64_t answers_ = 0;
  std::thread thread_;
};

// What StreamEpisodeResilient returns: the answers as StreamEpisode gives
// them for an uninterrupted run (status: the final one), and the attempts.
struct ResilientAnswers {
  EpisodeAnswers answers;
  std::vector<StreamAttempt> attempts;
};

// StreamEpisode over ResilientStream: writes `requests` (paced by
// stream_options.realtime and speed as StreamEpisode does; a resend after
// a break goes out at once, then the pacing goes on where it was), with
// stream_options.deadline_seconds covering all attempts. `on_answer`, if
// set, sees every answer as it comes, with its attempt. InvalidArgument
// as StreamEpisode and ResilientStream::Open, without calling a server.
[[nodiscard]] absl::StatusOr<ResilientAnswers> StreamEpisodeResilient(
    const std::vector<v1::EpisodeRequest>& requests,
    const StreamOptions& stream_options, const RetryOptions& retry_options,
    const ResilientStream::AnswerCallback& on_answer = nullptr);

}  // namespace wentwrong::client
