// The history API over the recorder's store, shared by gRPC (ListHistory,
// GetHistory, Feedback) and HTTP (/v1/history...): protobuf in, protobuf
// out, no transport. docs/store.md, "History" and "Feedback".
#pragma once

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "service/store/recorder.h"
#include "wentwrong/v1/service.pb.h"

namespace wentwrong::store {

// Each: FailedPrecondition when `recorder` is null (wentwrongd --no-store),
// Unavailable when its store is not reachable.

// InvalidArgument for a bad page size or page token (naming the field).
[[nodiscard]] absl::StatusOr<v1::ListHistoryResponse> ListHistory(
    const Recorder* recorder, const v1::ListHistoryRequest& request);

// NotFound naming the id when nothing was recorded under it.
[[nodiscard]] absl::StatusOr<v1::GetHistoryResponse> GetHistory(
    const Recorder* recorder, const v1::GetHistoryRequest& request);

// Stores `principal`'s feedback now, after ValidateFeedback: NotFound for
// an unknown episode, InvalidArgument naming the field otherwise; nothing
// is stored on an error.
[[nodiscard]] absl::StatusOr<v1::FeedbackResponse> AddFeedback(
    const Recorder* recorder, const v1::FeedbackRequest& request,
    const std::string& principal);

// The safe class (the first) of each model set in `models`, once each.
std::vector<std::string> SafeClassesOf(const v1::ListModelsResponse& models);

// The counts of the fleet view: until defaults to now, since to a day
// before until, the bucket to an hour, the robots to 10. InvalidArgument
// naming the field for a range that is empty or spans more buckets than
// the recorder's summary_max_buckets, or more robots than its
// summary_max_rows. `safe_causes`: the served model sets' safe classes.
[[nodiscard]] absl::StatusOr<v1::HistorySummaryResponse> SummarizeHistory(
    const Recorder* recorder, const v1::HistorySummaryRequest& request,
    std::vector<std::string> safe_causes);

}  // namespace wentwrong::store
