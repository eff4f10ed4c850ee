#include "service/store/history.h"

#include <chrono>
#include <memory>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "service/store/feedback.h"

namespace wentwrong::store {
namespace {

absl::StatusOr<std::shared_ptr<EpisodeStore>> StoreOf(
    const Recorder* recorder) {
  if (recorder == nullptr) {
    return absl::FailedPreconditionError(
        "this server records no episodes (--no-store)");
  }
  return recorder->store();
}

// The store and the episode `id` names (an episode id or #<record id>).
struct Found {
  std::shared_ptr<EpisodeStore> store;
  StoredEpisode episode;
};
absl::StatusOr<Found> Find(const Recorder* recorder, const std::string& id) {
  if (id.empty()) {
    return absl::InvalidArgumentError(
        "id: required (an episode id, or # and a record id)");
  }
  absl::StatusOr<std::shared_ptr<EpisodeStore>> store = StoreOf(recorder);
  if (!store.ok()) return store.status();
  absl::StatusOr<StoredEpisode> episode = (*store)->Get(id);
  if (!episode.ok()) return episode.status();
  return Found{*std::move(store), *std::move(episode)};
}

}  // namespace

absl::StatusOr<v1::ListHistoryResponse> ListHistory(
    const Recorder* recorder, const v1::ListHistoryRequest& request) {
  HistoryQuery query;
  query.robot_id = request.robot_id();
  query.site = request.site();
  query.cause = request.cause();
  query.since_us = request.since_us();
  query.until_us = request.until_us();
  if (request.labelled() == v1::ListHistoryRequest::LABELLED_YES) {
    query.labelled = true;
  } else if (request.labelled() == v1::ListHistoryRequest::LABELLED_NO) {
    query.labelled = false;
  }
  query.page_size = request.page_size() == 0 ? 50 : request.page_size();
  if (query.page_size > kMaxPageSize) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "page_size %d: at most %d", query.page_size, kMaxPageSize));
  }
  if (!request.page_token().empty() &&
      (!absl::SimpleAtoi(request.page_token(), &query.before_record_id) ||
       query.before_record_id <= 0)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "page_token \"%s\": not one this server gave", request.page_token()));
  }
  absl::StatusOr<std::shared_ptr<EpisodeStore>> store = StoreOf(recorder);
  if (!store.ok()) return store.status();
  absl::StatusOr<HistoryPage> page = (*store)->List(query);
  if (!page.ok()) return page.status();
  v1::ListHistoryResponse response;
  for (v1::HistoryEntry& entry : page->entries) {
    *response.add_episodes() = std::move(entry);
  }
  if (page->next_before_record_id != 0) {
    response.set_next_page_token(absl::StrCat(page->next_before_record_id));
  }
  return response;
}

absl::StatusOr<v1::GetHistoryResponse> GetHistory(
    const Recorder* recorder, const v1::GetHistoryRequest& request) {
  absl::StatusOr<Found> found = Find(recorder, request.id());
  if (!found.ok()) return found.status();
  StoredEpisode* episode = &found->episode;
  v1::GetHistoryResponse response;
  *response.mutable_entry() = std::move(episode->entry);
  *response.mutable_record() = std::move(episode->record);
  for (v1::Feedback& f : episode->feedback) {
    *response.add_feedback() = std::move(f);
  }
  return response;
}

absl::StatusOr<v1::FeedbackResponse> AddFeedback(
    const Recorder* recorder, const v1::FeedbackRequest& request,
    const std::string& principal) {
  absl::StatusOr<Found> found = Find(recorder, request.id());
  if (!found.ok()) return found.status();
  const StoredEpisode* episode = &found->episode;
  v1::Feedback feedback;
  feedback.set_cause(request.cause());
  if (request.has_onset_seconds()) {
    feedback.set_onset_seconds(request.onset_seconds());
  }
  feedback.set_note(request.note());
  feedback.set_principal(principal);
  feedback.set_at_us(std::chrono::duration_cast<std::chrono::microseconds>(
                         std::chrono::system_clock::now().time_since_epoch())
                         .count());
  if (absl::Status valid = ValidateFeedback(*episode, feedback); !valid.ok()) {
    return valid;
  }
  const int64_t record_id = episode->entry.record_id();
  if (absl::Status added = found->store->AddFeedback(record_id, feedback);
      !added.ok()) {
    return added;
  }
  if (recorder != nullptr) recorder->NotifyFeedback(*episode, feedback);
  v1::FeedbackResponse response;
  response.set_record_id(record_id);
  *response.mutable_feedback() = std::move(feedback);
  return response;
}

}  // namespace wentwrong::store
