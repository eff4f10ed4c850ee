// StreamEpisode: one reactor per stream, and the registry of live streams
// that ends idle ones and lets a drain wait for running ones.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <thread>

#include "absl/base/thread_annotations.h"
#include "grpcpp/grpcpp.h"
#include "service/episode_recording.h"
#include "service/metrics.h"
#include "service/security/limits.h"
#include "service/security/principal.h"
#include "service/service_core.h"
#include "service/session.h"
#include "service/work_pool.h"
#include "wentwrong/v1/service.grpc.pb.h"

namespace wentwrong::service {

class EpisodeReactor;

// The live stream reactors. A reaper thread ends streams that made no
// progress (no request read, no response written) for `idle_timeout_s`
// seconds with DEADLINE_EXCEEDED. The streams' long work (Start, End, the
// identification at the first detection) runs on `work_threads` threads of
// a WorkPool (0: inline on gRPC's callback threads). Thread-safe.
class StreamRegistry {
 public:
  // idle_timeout_s <= 0: streams are never reaped (no thread runs).
  explicit StreamRegistry(double idle_timeout_s, int work_threads = 0);
  StreamRegistry(const StreamRegistry&) = delete;
  StreamRegistry& operator=(const StreamRegistry&) = delete;
  // Stops the reaper. Every reactor must have been removed (the gRPC
  // server shut down) before.
  ~StreamRegistry();

  void Add(EpisodeReactor* reactor);
  void Remove(EpisodeReactor* reactor);
  size_t size() const;
  // Blocks until no stream is live or `timeout_s` passed; true when none.
  bool WaitEmpty(double timeout_s);
  // Ends every live stream with `status` (EndWith); returns how many were
  // live. Streams added meanwhile are not ended.
  size_t EndAll(const grpc::Status& status);
  double idle_timeout_s() const { return idle_timeout_s_; }
  WorkPool& work() { return work_; }

 private:
  void ReapLoop();

  const double idle_timeout_s_;
  mutable std::mutex mu_;
  std::condition_variable changed_;
  std::set<EpisodeReactor*> reactors_ ABSL_GUARDED_BY(mu_);
  bool stop_ ABSL_GUARDED_BY(mu_) = false;
  std::thread reaper_;
  WorkPool work_;  // empty by the destructor: every stream has ended
};

// One StreamEpisode call. Requests are read one at a time and handled in
// order; answers are queued and written one at a time in order. Reading
// pauses while more than kMaxQueuedResponses answers wait to be written, so
// a client that does not read cannot grow the server's memory. A Start with
// options.resume (service.proto, Resume) is refused unless its
// model_version is the session's; then SessionInfo is sent and the first
// answers_received answers the session makes are dropped, not queued.
// Requests come as bytes and are parsed here: a request that does not
// parse as an EpisodeRequest ends the stream with INVALID_ARGUMENT (and no
// Identification); only a half-close answers as End does. Answers are
// serialized as they are queued. Created by the service, deleted by itself
// in OnDone.
//
// Start, End (or the half-close) and the Identification that follows a
// first detection are made on the registry's WorkPool: the StepResult of
// the detecting observation is queued at once, the Identification after
// it, and the stream reads its next request only once the work is done, so
// the answers and their order are those of inline handling. Finish waits
// for work in flight (it may not delete the session under it).
class EpisodeReactor final
    : public grpc::ServerBidiReactor<grpc::ByteBuffer, grpc::ByteBuffer> {
 public:
  static constexpr size_t kMaxQueuedResponses = 8;

  // `principal`: who the stream comes from (its credential was checked
  // before; "anonymous" when the server checks no tokens). `lease`: its
  // place under the limits per connection and per token, taken before;
  // each request read is charged to it, and one over a limit ends the
  // stream with RESOURCE_EXHAUSTED naming the limit (not a RequestError,
  // so that a session's answers do not depend on the client's pace).
  EpisodeReactor(grpc::CallbackServerContext* context, ServiceCore* core,
                 StreamRegistry* registry, security::Principal principal,
                 security::Limits::Lease lease);

  const security::Principal& principal() const { return principal_; }

  void OnReadDone(bool ok) override;
  void OnWriteDone(bool ok) override;
  void OnCancel() override;
  void OnDone() override;

  // For the reaper: ends the stream with DEADLINE_EXCEEDED when it made no
  // progress since `cutoff_ns` (steady clock).
  void ExpireIfIdleSince(int64_t cutoff_ns);
  // For a drain at its timeout: ends the stream with `status` (answers
  // still queued are dropped) and the drain's retry hint in its trailing
  // metadata (ServiceCore::kRetryPushbackKey), unless it is ending already.
  void EndWith(const grpc::Status& status);
  // Keeps the reactor alive across OnDone (the reaper holds one).
  void Ref() { refs_.fetch_add(1); }
  void Unref();

 private:
  ~EpisodeReactor() override;
  // Handles request_ (the first must be Start) and returns the answers;
  // sets *finish when the stream is to end (OK after End).
  std::vector<v1::EpisodeResponse> Handle(std::optional<grpc::Status>* finish);
  // Starts the session for request_ (a Start), checking options.resume;
  // returns SessionInfo or sets *finish.
  std::vector<v1::EpisodeResponse> HandleStart(
      std::optional<grpc::Status>* finish);
  // Drops from `answers` those a resuming client already has.
  void Suppress(std::vector<v1::EpisodeResponse>* answers);
  // The client closed its side: answers as if End came.
  std::vector<v1::EpisodeResponse> HandleHalfClose(
      std::optional<grpc::Status>* finish);
  // Runs `work` (which ends with Deliver) on the registry's pool; skipped
  // when the stream is ending meanwhile.
  void Offload(std::function<void()> work);
  // Serializes and queues `answers`, asks for `finish` if set, and starts
  // what can start. `then_work`: handling of this request goes on in work
  // about to be offloaded (reading stays paused, Finish waits for it);
  // otherwise the next request may be read.
  void Deliver(std::vector<v1::EpisodeResponse> answers,
               std::optional<grpc::Status> finish, bool then_work);
  // Asks for the stream to end with `status` once the queue is written (OK)
  // or at once (errors drop the queue).
  void RequestFinish(grpc::Status status, EpisodeOutcome outcome)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Starts what can start: the next write, the next read, or Finish.
  void Pump(std::unique_lock<std::mutex>& lock)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  void Touch();
  // Adds the drain's retry hint to the trailing metadata (before Finish).
  void AddRetryHint() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  grpc::CallbackServerContext* const context_;
  ServiceCore* const core_;
  StreamRegistry* const registry_;
  const security::Principal principal_;
  // The session's observer, recording the episode when a store is on.
  const std::unique_ptr<EpisodeRecording> observer_;
  std::atomic<int> refs_{1};
  std::atomic<int64_t> last_progress_ns_;

  // Touched only by the read path (one read at a time) and the destructor.
  grpc::ByteBuffer read_buffer_;
  v1::EpisodeRequest request_;
  std::unique_ptr<Session> session_;
  ServiceCore::Slot slot_;
  security::Limits::Lease lease_;
  uint64_t last_seq_ = 0;
  uint64_t to_suppress_ = 0;  // answers of a resumed stream still to drop

  std::mutex mu_;
  std::deque<grpc::ByteBuffer> queue_ ABSL_GUARDED_BY(mu_);  // serialized
  bool writing_ ABSL_GUARDED_BY(mu_) = false;  // queue_.front() in flight
  bool reading_ ABSL_GUARDED_BY(mu_) = true;   // a read out or in handling
  bool input_done_ ABSL_GUARDED_BY(mu_) = false;
  bool working_ ABSL_GUARDED_BY(mu_) = false;  // work out on the pool
  std::optional<grpc::Status> finish_ ABSL_GUARDED_BY(mu_);
  bool finished_ ABSL_GUARDED_BY(mu_) = false;  // Finish called
  EpisodeOutcome outcome_ ABSL_GUARDED_BY(mu_) = EpisodeOutcome::kCancelled;
};

}  // namespace wentwrong::service
