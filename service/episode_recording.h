// The recording of one episode for the episode store (docs/store.md): a
// SessionObserver in front of the session's other observers that keeps the
// steps as the session stepped them, plus what the stream layer hands it
// (the requests accepted, the answers made, how the stream ended), and at
// the end submits the whole record to the recorder's queue. The session
// knows nothing of it; without a recorder it only passes calls on.
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "service/metrics.h"
#include "service/session.h"
#include "service/store/recorder.h"
#include "wentwrong/v1/service.pb.h"

namespace wentwrong::service {

// Limits of the Start fields the store indexes (Start.robot_id, .site,
// .labels): longer ones refuse the Start with INVALID_ARGUMENT naming the
// field.
inline constexpr size_t kMaxRobotIdBytes = 128;
inline constexpr size_t kMaxSiteBytes = 128;
inline constexpr size_t kMaxStartLabels = 16;
inline constexpr size_t kMaxLabelKeyBytes = 64;
inline constexpr size_t kMaxLabelValueBytes = 256;

// InvalidArgument naming the field when robot_id, site or labels pass the
// limits above.
[[nodiscard]] absl::Status ValidateStartTags(const v1::Start& start);

struct RecordingOptions {
  // Most bytes one episode's recording keeps (--store-max-episode-bytes,
  // the encoded size): past it steps, requests and refusals are no longer
  // kept, the record is marked truncated (wentwrong_store_truncated_total)
  // and the stream goes on. Identifications and the ending are always
  // kept.
  uint64_t max_episode_bytes = 16ull << 20;
};

// One episode's recording. Its calls come from the stream's (or call's)
// one logical thread, in order, as the session's do.
class EpisodeRecording final : public SessionObserver {
 public:
  // `recorder` null: records nothing. `inner` gets every observer call.
  EpisodeRecording(store::Recorder* recorder, RecordingOptions options,
                   std::unique_ptr<SessionObserver> inner,
                   std::string principal, std::string transport);
  ~EpisodeRecording() override;

  bool recording() const { return recorder_ != nullptr; }

  // A request the session (or the stream layer, for a Start) handled and
  // the answers it made, suppressed ones of a resumed stream included. An
  // observation whose identification was deferred (Session::TakeDeferred)
  // comes twice: with its StepResult, then with the Identification.
  void OnHandled(const v1::EpisodeRequest& request,
                 const std::vector<v1::EpisodeResponse>& answers);
  // The episode is over: submits the record (once; later calls do
  // nothing). A recording destroyed unfinished submits as cancelled.
  void Finish(EpisodeOutcome outcome, int code, const std::string& message);

  void OnStep(const std::vector<std::string>& engines,
              const std::vector<double>& seconds) override;
  void OnRefused(int code) override;
  void OnDetection(const v1::Detection& detection) override;
  void OnIdentification(const v1::Identification& identification,
                        const std::vector<double>& seconds) override;
  void OnRawCounts(const RawCounts& delta) override;
  const std::atomic<bool>* WatchFlag(const v1::SessionInfo& info) override;
  void OnWatchedStep(const v1::SessionInfo& info,
                     const v1::Observation& observation,
                     const v1::StepResult& step) override;
  void OnSessionIdentification(const v1::SessionInfo& info,
                               const v1::Identification& id) override;
  void OnSessionClosed(const v1::SessionInfo& info) override;

 private:
  // Counts `bytes` against the cap; false (and the record truncated) when
  // they do not fit.
  bool Fits(uint64_t bytes);

  store::Recorder* const recorder_;
  const RecordingOptions options_;
  const std::unique_ptr<SessionObserver> inner_;
  const std::atomic<bool>* inner_watch_ = nullptr;
  std::atomic<bool> always_{true};
  v1::EpisodeRecord record_;
  uint64_t bytes_ = 0;
  bool started_ = false;
  bool finished_ = false;
};

}  // namespace wentwrong::service
