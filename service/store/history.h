// The history API over the recorder's store, shared by gRPC (ListHistory,
// GetHistory, Feedback) and HTTP (/v1/history...): protobuf in, protobuf
// out, no transport. docs/store.md, "History" and "Feedback".
#pragma once

#include <string>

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

}  // namespace wentwrong::store
