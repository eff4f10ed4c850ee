// The query parameters of GET /v1/history and GET /v1/history/summary as
// the requests of their gRPC methods (docs/store.md). Each bad parameter is
// InvalidArgument naming it.
#pragma once

#include "absl/status/statusor.h"
#include "wentwrong/v1/service.pb.h"

namespace httplib {
struct Request;
}  // namespace httplib

namespace wentwrong::service {

// ?robot=&site=&cause=&since=&until=&labelled=&page_size=&page_token=
[[nodiscard]] absl::StatusOr<v1::ListHistoryRequest> HistoryListParams(
    const httplib::Request& req);

// ?robot=&site=&since=&until=&bucket=&by=&robots=: since and until as in
// the listing, bucket in seconds or as a duration (90s, 15m, 1h, 1d), by
// cause, robot or site, robots a count.
[[nodiscard]] absl::StatusOr<v1::HistorySummaryRequest> HistorySummaryParams(
    const httplib::Request& req);

}  // namespace wentwrong::service
