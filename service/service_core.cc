#include "service/service_core.h"

#include <utility>

#include "absl/strings/str_format.h"

namespace wentwrong::service {

ServiceCore::ServiceCore(ModelRegistry* models, Metrics* metrics,
                         uint32_t max_sessions, SessionOptions session_options,
                         EpisodeFeed* feed)
    : models_(models),
      metrics_(metrics),
      feed_(feed),
      max_sessions_(max_sessions),
      session_options_(std::move(session_options)) {}

ServiceCore::Slot& ServiceCore::Slot::operator=(Slot&& other) noexcept {
  if (this != &other) {
    Release();
    core_ = other.core_;
    other.core_ = nullptr;
  }
  return *this;
}

void ServiceCore::Slot::Release() {
  if (core_ == nullptr) return;
  core_->open_.fetch_sub(1);
  core_->metrics_->SessionClosed();
  core_ = nullptr;
}

absl::StatusOr<ServiceCore::Slot> ServiceCore::Admit() {
  if (draining()) {
    return absl::UnavailableError(
        "draining: the server is shutting down and takes no new sessions; "
        "retry on another replica");
  }
  uint32_t open = open_.load();
  do {
    if (open >= max_sessions_) {
      return absl::ResourceExhaustedError(
          absl::StrFormat("%d sessions are open, the most this server takes "
                          "(--max-sessions %d)",
                          open, max_sessions_));
    }
  } while (!open_.compare_exchange_weak(open, open + 1));
  metrics_->SessionOpened();
  return Slot(this);
}

absl::StatusOr<std::unique_ptr<Session>> ServiceCore::StartSession(
    const v1::Start& start, SessionObserver* observer, Slot* slot) {
  // Before anything looks a name up: bounded names, bounded echoes.
  if (absl::Status s = CheckStartRequest(start, session_options_); !s.ok()) {
    return s;
  }
  if (absl::Status tags = ValidateStartTags(start); !tags.ok()) return tags;
  absl::StatusOr<Slot> admitted = Admit();
  if (!admitted.ok()) return admitted.status();
  // A resumed stream must run on the version it began on.
  absl::StatusOr<std::shared_ptr<const ServingModelSet>> models =
      start.options().has_resume()
          ? models_->FindVersion(start.model_set(),
                                 start.options().resume().model_version())
          : models_->Find(start.model_set());
  if (!models.ok()) return models.status();
  absl::StatusOr<std::unique_ptr<Session>> session =
      Session::Create(start, *std::move(models), session_options_, observer);
  if (!session.ok()) return session.status();
  *slot = *std::move(admitted);
  return session;
}

absl::StatusOr<v1::IdentifyResponse> ServiceCore::Identify(
    const v1::IdentifyRequest& request, const std::string& principal) {
  if (absl::Status tags = ValidateStartTags(request.start()); !tags.ok()) {
    return tags;
  }
  absl::StatusOr<Slot> slot = Admit();
  if (!slot.ok()) return slot.status();
  if (absl::Status s = CheckStartRequest(request.start(), session_options_);
      !s.ok()) {
    metrics_->EpisodeEnded(EpisodeOutcome::kError);
    return s;
  }
  absl::StatusOr<std::shared_ptr<const ServingModelSet>> models =
      models_->Find(request.start().model_set());
  if (!models.ok()) {
    metrics_->EpisodeEnded(EpisodeOutcome::kError);
    return models.status();
  }
  std::unique_ptr<EpisodeRecording> recording =
      NewRecording(principal, "identify");
  absl::StatusOr<v1::IdentifyResponse> response = RunIdentify(
      request, *std::move(models), session_options_, recording.get());
  metrics_->EpisodeEnded(response.ok() ? EpisodeOutcome::kIdentified
                                       : EpisodeOutcome::kError);
  if (recording->recording() && response.ok()) {
    // The requests as the call stands for them, each with its answers.
    std::vector<v1::EpisodeResponse> answers;
    v1::EpisodeResponse& info = answers.emplace_back();
    *info.mutable_session() = response->session();
    for (const v1::EpisodeRequest& expanded : ExpandIdentifyRequest(request)) {
      for (const v1::EpisodeResponse& error : response->errors()) {
        if (error.seq() == expanded.seq()) answers.push_back(error);
      }
      if (expanded.has_end()) {
        for (const v1::Identification& id : response->identifications()) {
          v1::EpisodeResponse& answer = answers.emplace_back();
          answer.set_seq(expanded.seq());
          *answer.mutable_identification() = id;
        }
      }
      recording->OnHandled(expanded, answers);
      answers.clear();
    }
  }
  if (response.ok()) {
    recording->Finish(EpisodeOutcome::kIdentified, 0, "");
  } else {
    recording->Finish(EpisodeOutcome::kError,
                      static_cast<int>(response.status().code()),
                      std::string(response.status().message()));
  }
  return response;
}

std::unique_ptr<SessionObserver> ServiceCore::NewSessionObserver() const {
  std::unique_ptr<SessionObserver> metrics = metrics_->NewSessionObserver();
  if (feed_ == nullptr) return metrics;
  return feed_->NewObserver(std::move(metrics));
}

std::unique_ptr<EpisodeRecording> ServiceCore::NewRecording(
    std::string principal, std::string transport) const {
  return std::make_unique<EpisodeRecording>(
      recorder_, recording_options_, NewSessionObserver(), std::move(principal),
      std::move(transport));
}

v1::ListModelsResponse ServiceCore::ListModels() const {
  v1::ListModelsResponse response;
  for (v1::ModelSetSummary& set : models_->List()) {
    *response.add_model_sets() = std::move(set);
  }
  return response;
}

}  // namespace wentwrong::service
