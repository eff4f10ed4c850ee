// What the gRPC service and the HTTP endpoints share: the model registry,
// the metrics, the dashboard's episode feed, the session limits, the count
// of open sessions and the draining flag. Owned by Server; every method is
// thread-safe.
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "service/episode_feed.h"
#include "service/episode_recording.h"
#include "service/metrics.h"
#include "service/serving_models.h"
#include "service/session.h"
#include "service/store/recorder.h"
#include "wentwrong/v1/service.pb.h"

namespace wentwrong::service {

class ServiceCore {
 public:
  // `models`, `metrics` and `feed` must outlive the core; `feed` may be
  // null (no dashboard). `max_sessions` is --max-sessions.
  ServiceCore(ModelRegistry* models, Metrics* metrics, uint32_t max_sessions,
              SessionOptions session_options, EpisodeFeed* feed = nullptr);
  ServiceCore(const ServiceCore&) = delete;
  ServiceCore& operator=(const ServiceCore&) = delete;

  // One open session's place under --max-sessions; released (and
  // wentwrong_active_sessions lowered) when destroyed.
  class Slot {
   public:
    Slot() = default;
    explicit Slot(ServiceCore* core) : core_(core) {}
    Slot(Slot&& other) noexcept : core_(other.core_) { other.core_ = nullptr; }
    Slot& operator=(Slot&& other) noexcept;
    Slot(const Slot&) = delete;
    Slot& operator=(const Slot&) = delete;
    ~Slot() { Release(); }
    void Release();

   private:
    ServiceCore* core_ = nullptr;
  };

  // A slot for a new session: Unavailable "draining" while draining,
  // ResourceExhausted naming --max-sessions when the limit is reached.
  [[nodiscard]] absl::StatusOr<Slot> Admit();

  // Admits and starts a session for `start` (model set found through the
  // registry: NotFound for an unknown set; a resumed stream's
  // (start.options.resume) exact version through FindVersion:
  // FailedPrecondition when it is not available; ValidateStartTags'
  // errors; then Session::Create's errors).
  // `observer` may be null and must outlive the session.
  [[nodiscard]] absl::StatusOr<std::unique_ptr<Session>> StartSession(
      const v1::Start& start, SessionObserver* observer, Slot* slot);

  // A whole episode (gRPC Identify and POST /v1/identify): admitted like a
  // stream, answered by RunIdentify, counted in the metrics, recorded as
  // `principal`'s.
  [[nodiscard]] absl::StatusOr<v1::IdentifyResponse> Identify(
      const v1::IdentifyRequest& request, const std::string& principal = "");

  v1::ListModelsResponse ListModels() const;

  // The observer of one session: the metrics' one, wrapped by the episode
  // feed's when there is a feed. Serves one session at a time.
  std::unique_ptr<SessionObserver> NewSessionObserver() const;

  // Records every session from now on into `recorder` (null: none), which
  // must outlive the core. Called before serving.
  void SetRecorder(store::Recorder* recorder, RecordingOptions options) {
    recorder_ = recorder;
    recording_options_ = options;
  }
  store::Recorder* recorder() const { return recorder_; }
  // NewSessionObserver's observer behind the recording of one episode
  // (which only passes calls on without a recorder). `principal`: who
  // sends it; `transport`: "stream" or "identify".
  std::unique_ptr<EpisodeRecording> NewRecording(std::string principal,
                                                 std::string transport) const;

  // The retry hint of every UNAVAILABLE a drain answers (a session refused
  // while draining, a stream ended at --drain-timeout): trailing metadata
  // kRetryPushbackKey, gRPC's standard retry pushback, saying how many
  // milliseconds a client should wait before it retries (on another
  // replica: this one is going away).
  static constexpr char kRetryPushbackKey[] = "grpc-retry-pushback-ms";
  static constexpr int kDrainRetryPushbackMs = 1000;

  // From now on Admit refuses with Unavailable.
  void StartDraining() { draining_.store(true); }
  bool draining() const { return draining_.load(); }
  uint32_t open_sessions() const { return open_.load(); }

  ModelRegistry& models() const { return *models_; }
  Metrics& metrics() const { return *metrics_; }
  EpisodeFeed* feed() const { return feed_; }  // null: no dashboard
  const SessionOptions& session_options() const { return session_options_; }

 private:
  ModelRegistry* const models_;
  Metrics* const metrics_;
  EpisodeFeed* const feed_;
  const uint32_t max_sessions_;
  const SessionOptions session_options_;
  store::Recorder* recorder_ = nullptr;
  RecordingOptions recording_options_;
  std::atomic<uint32_t> open_{0};
  std::atomic<bool> draining_{false};
};

}  // namespace wentwrong::service
