#include "service/store/history.h"

#include <algorithm>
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

std::vector<std::string> SafeClassesOf(const v1::ListModelsResponse& models) {
  std::vector<std::string> safe;
  for (const v1::ModelSetSummary& set : models.model_sets()) {
    if (set.classes().empty()) continue;
    if (std::find(safe.begin(), safe.end(), set.classes(0)) == safe.end()) {
      safe.push_back(set.classes(0));
    }
  }
  return safe;
}

absl::StatusOr<v1::HistorySummaryResponse> SummarizeHistory(
    const Recorder* recorder, const v1::HistorySummaryRequest& request,
    std::vector<std::string> safe_causes) {
  absl::StatusOr<std::shared_ptr<EpisodeStore>> store = StoreOf(recorder);
  if (!store.ok()) return store.status();
  const RecorderOptions& limits = recorder->options();
  constexpr int64_t kSecond = 1'000'000;
  SummaryQuery query;
  query.robot_id = request.robot_id();
  query.site = request.site();
  query.until_us =
      request.until_us() != 0
          ? request.until_us()
          : std::chrono::duration_cast<std::chrono::microseconds>(
                std::chrono::system_clock::now().time_since_epoch())
                .count();
  query.since_us =
      request.since_us() != 0
          ? request.since_us()
          : std::max<int64_t>(0, query.until_us - 86'400 * kSecond);
  for (const auto& [name, us] : {std::pair{"since", query.since_us},
                                 std::pair{"until", query.until_us}}) {
    if (us < 0 || us > kMaxTimeUs) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "%s: %d us is not a time from 1970 to 9999", name, us));
    }
  }
  if (query.since_us >= query.until_us) {
    return absl::InvalidArgumentError(
        absl::StrFormat("since: %.3f s is not before until (%.3f s)",
                        query.since_us / 1e6, query.until_us / 1e6));
  }
  const int64_t bucket_s =
      request.bucket_seconds() == 0 ? 3600 : request.bucket_seconds();
  query.bucket_us = bucket_s * kSecond;
  const int64_t span = query.until_us - query.since_us;
  const int64_t buckets = (span + query.bucket_us - 1) / query.bucket_us;
  if (buckets > limits.summary_max_buckets) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "bucket %d s: the range's %.0f s would make %d buckets, at most %d "
        "(--history-summary-max-buckets); ask for a longer bucket or a "
        "shorter range",
        bucket_s, span / 1e6, buckets, limits.summary_max_buckets));
  }
  query.by = request.by();
  query.robots = request.robots() == 0 ? 10 : request.robots();
  if (query.robots > limits.summary_max_rows) {
    return absl::InvalidArgumentError(
        absl::StrFormat("robots %d: at most %d (--history-summary-max-rows)",
                        query.robots, limits.summary_max_rows));
  }
  query.max_counts = limits.summary_max_rows;
  query.safe_causes = std::move(safe_causes);
  return (*store)->Summarize(query);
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
