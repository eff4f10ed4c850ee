#include "service/episode_recording.h"

#include <chrono>
#include <utility>

#include "absl/strings/str_format.h"

namespace wentwrong::service {
namespace {

int64_t NowUs() {
  return std::chrono::duration_cast<std::chrono::microseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

absl::Status TooLong(const std::string& field, size_t bytes, size_t limit) {
  return absl::InvalidArgumentError(
      absl::StrFormat("%s: %d bytes, at most %d", field, bytes, limit));
}

v1::RecordedEnding::Kind EndingKind(EpisodeOutcome outcome) {
  switch (outcome) {
    case EpisodeOutcome::kIdentified:
      return v1::RecordedEnding::KIND_COMPLETED;
    case EpisodeOutcome::kError:
      return v1::RecordedEnding::KIND_ERROR;
    case EpisodeOutcome::kCancelled:
      return v1::RecordedEnding::KIND_CANCELLED;
    case EpisodeOutcome::kIdle:
      return v1::RecordedEnding::KIND_IDLE;
  }
  return v1::RecordedEnding::KIND_UNSPECIFIED;
}

}  // namespace

absl::Status ValidateStartTags(const v1::Start& start) {
  if (start.robot_id().size() > kMaxRobotIdBytes) {
    return TooLong("start.robot_id", start.robot_id().size(), kMaxRobotIdBytes);
  }
  if (start.site().size() > kMaxSiteBytes) {
    return TooLong("start.site", start.site().size(), kMaxSiteBytes);
  }
  if (static_cast<size_t>(start.labels_size()) > kMaxStartLabels) {
    return absl::InvalidArgumentError(
        absl::StrFormat("start.labels: %d labels, at most %d",
                        start.labels_size(), kMaxStartLabels));
  }
  for (const auto& [key, value] : start.labels()) {
    if (key.empty()) {
      return absl::InvalidArgumentError("start.labels: an empty key");
    }
    if (key.size() > kMaxLabelKeyBytes) {
      return TooLong("start.labels key", key.size(), kMaxLabelKeyBytes);
    }
    if (value.size() > kMaxLabelValueBytes) {
      return TooLong(absl::StrFormat("start.labels[\"%s\"]", key), value.size(),
                     kMaxLabelValueBytes);
    }
  }
  return absl::OkStatus();
}

EpisodeRecording::EpisodeRecording(store::Recorder* recorder,
                                   RecordingOptions options,
                                   std::unique_ptr<SessionObserver> inner,
                                   std::string principal, std::string transport)
    : recorder_(recorder), options_(options), inner_(std::move(inner)) {
  if (recorder_ == nullptr) return;
  record_.set_principal(std::move(principal));
  record_.set_transport(std::move(transport));
}

EpisodeRecording::~EpisodeRecording() {
  Finish(EpisodeOutcome::kCancelled, /*CANCELLED*/ 1, "");
}

bool EpisodeRecording::Fits(uint64_t bytes) {
  if (!record_.truncated() && bytes_ + bytes <= options_.max_episode_bytes) {
    bytes_ += bytes;
    return true;
  }
  record_.set_truncated(true);
  record_.set_omitted_items(record_.omitted_items() + 1);
  return false;
}

void EpisodeRecording::OnHandled(
    const v1::EpisodeRequest& request,
    const std::vector<v1::EpisodeResponse>& answers) {
  if (recorder_ == nullptr || finished_) return;
  // Steps the session made for this request came before it returned.
  for (int i = record_.steps_size() - 1; i >= 0 && record_.steps(i).seq() == 0;
       --i) {
    record_.mutable_steps(i)->set_seq(request.seq());
  }
  switch (request.kind_case()) {
    case v1::EpisodeRequest::kStart:
      if (!started_) {
        started_ = true;
        *record_.mutable_start() = request.start();
        record_.set_started_at_us(NowUs());
        bytes_ += request.ByteSizeLong();
      }
      break;
    case v1::EpisodeRequest::kObservation:
      break;  // kept as its step
    default: {
      bool refused = false;
      for (const v1::EpisodeResponse& answer : answers) {
        refused =
            refused || (answer.has_error() &&
                        request.kind_case() != v1::EpisodeRequest::kRawBatch);
      }
      if (!refused && Fits(request.ByteSizeLong())) {
        *record_.add_requests() = request;
      }
    }
  }
  for (const v1::EpisodeResponse& answer : answers) {
    if (answer.has_session()) {
      *record_.mutable_session() = answer.session();
    } else if (answer.has_identification()) {
      // Kept whatever the cap: the verdicts are what the store is for.
      *record_.add_identifications() = answer;
    } else if (answer.has_error() && Fits(answer.ByteSizeLong())) {
      *record_.add_refusals() = answer;
    }
  }
}

void EpisodeRecording::Finish(EpisodeOutcome outcome, int code,
                              const std::string& message) {
  if (recorder_ == nullptr || finished_) return;
  finished_ = true;
  // No session began (no Start, or a Start refused): nothing to record.
  if (!started_ || !record_.has_session()) return;
  record_.set_ended_at_us(NowUs());
  v1::RecordedEnding* ending = record_.mutable_ending();
  ending->set_kind(EndingKind(outcome));
  ending->set_code(code);
  ending->set_message(message);
  recorder_->Submit(std::move(record_));
}

void EpisodeRecording::OnStep(const std::vector<std::string>& engines,
                              const std::vector<double>& seconds) {
  if (inner_ != nullptr) inner_->OnStep(engines, seconds);
}

void EpisodeRecording::OnRefused(int code) {
  if (inner_ != nullptr) inner_->OnRefused(code);
}

void EpisodeRecording::OnDetection(const v1::Detection& detection) {
  if (inner_ != nullptr) inner_->OnDetection(detection);
}

void EpisodeRecording::OnIdentification(
    const v1::Identification& identification,
    const std::vector<double>& seconds) {
  if (inner_ != nullptr) inner_->OnIdentification(identification, seconds);
}

void EpisodeRecording::OnRawCounts(const RawCounts& delta) {
  if (inner_ != nullptr) inner_->OnRawCounts(delta);
}

const std::atomic<bool>* EpisodeRecording::WatchFlag(
    const v1::SessionInfo& info) {
  inner_watch_ = inner_ != nullptr ? inner_->WatchFlag(info) : nullptr;
  if (recorder_ == nullptr) return inner_watch_;
  *record_.mutable_session() = info;
  return &always_;  // every step is recorded
}

void EpisodeRecording::OnWatchedStep(const v1::SessionInfo& info,
                                     const v1::Observation& observation,
                                     const v1::StepResult& step) {
  if (recorder_ != nullptr && !finished_ &&
      Fits(observation.ByteSizeLong() + step.ByteSizeLong() + 8)) {
    v1::RecordedStep* recorded = record_.add_steps();
    *recorded->mutable_observation() = observation;
    *recorded->mutable_result() = step;
  }
  if (inner_watch_ != nullptr &&
      inner_watch_->load(std::memory_order_seq_cst)) {
    inner_->OnWatchedStep(info, observation, step);
  }
}

void EpisodeRecording::OnSessionIdentification(const v1::SessionInfo& info,
                                               const v1::Identification& id) {
  if (inner_ != nullptr) inner_->OnSessionIdentification(info, id);
}

void EpisodeRecording::OnSessionClosed(const v1::SessionInfo& info) {
  if (inner_ != nullptr) inner_->OnSessionClosed(info);
}

}  // namespace wentwrong::service
