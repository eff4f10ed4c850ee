// The statements of EpisodeStore::Summarize over a SqlBackend, shared by
// SQLite and PostgreSQL (sql_episode_store.cc runs them in one transaction).
#pragma once

#include "absl/status/statusor.h"
#include "service/store/episode_store.h"
#include "service/store/sql_backend.h"
#include "wentwrong/v1/service.pb.h"

namespace wentwrong::store {

// Checks `query` (InvalidArgument naming the field) without a database.
[[nodiscard]] absl::Status CheckSummaryQuery(const SummaryQuery& query);

// The summary of the `episodes` table, read through `exec`; `query` has
// passed CheckSummaryQuery.
[[nodiscard]] absl::StatusOr<v1::HistorySummaryResponse> RunSummary(
    SqlExecutor& exec, const SummaryQuery& query);

}  // namespace wentwrong::store
