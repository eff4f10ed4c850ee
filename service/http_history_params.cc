#include "service/http_history_params.h"

#include <httplib.h>

#include <cmath>
#include <string>

#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_format.h"
#include "absl/time/time.h"
#include "service/store/episode_store.h"

namespace wentwrong::service {
namespace {

// A time parameter of /v1/history: RFC 3339 or seconds since 1970, as
// microseconds. InvalidArgument naming the parameter, also for a time
// before 1970 or past store::kMaxTimeUs (which no conversion overflows).
absl::StatusOr<int64_t> TimeParam(const httplib::Request& req,
                                  const char* name) {
  if (!req.has_param(name)) return 0;
  const std::string text = req.get_param_value(name);
  const auto out_of_range = [&] {
    return absl::InvalidArgumentError(absl::StrFormat(
        "%s \"%s\": want a time from 1970 to 9999", name, text));
  };
  double seconds = 0;
  if (absl::SimpleAtod(text, &seconds)) {
    const double us = seconds * 1e6;
    if (!(us >= 0 && us <= static_cast<double>(store::kMaxTimeUs))) {
      return out_of_range();
    }
    return static_cast<int64_t>(us);
  }
  absl::Time time;
  std::string error;
  if (absl::ParseTime(absl::RFC3339_full, text, &time, &error)) {
    if (time < absl::UnixEpoch() ||
        time > absl::FromUnixMicros(store::kMaxTimeUs)) {
      return out_of_range();
    }
    return absl::ToUnixMicros(time);
  }
  return absl::InvalidArgumentError(absl::StrFormat(
      "%s \"%s\": want RFC 3339 (2026-12-22T08:00:00Z) or seconds since "
      "1970",
      name, text));
}

// A bucket: whole seconds, or a duration (90s, 15m, 1h, 1d).
absl::StatusOr<uint32_t> BucketParam(const std::string& text) {
  const auto refuse = [&] {
    return absl::InvalidArgumentError(absl::StrFormat(
        "bucket \"%s\": want whole seconds (3600) or a duration (15m, 1h, "
        "1d) of 1 s to 2^32-1 s",
        text));
  };
  double seconds = 0;
  absl::Duration duration;
  if (absl::SimpleAtod(text, &seconds)) {
    // taken as it is
  } else if (absl::EndsWith(text, "d") &&
             absl::SimpleAtod(text.substr(0, text.size() - 1), &seconds)) {
    seconds *= 86400;
  } else if (absl::ParseDuration(text, &duration)) {
    seconds = absl::ToDoubleSeconds(duration);
  } else {
    return refuse();
  }
  if (!(seconds >= 1 && seconds <= UINT32_MAX) ||
      seconds != std::floor(seconds)) {
    return refuse();
  }
  return static_cast<uint32_t>(seconds);
}

// robot, site, since and until, which the listing and the summary share.
template <typename Request>
absl::Status RangeParams(const httplib::Request& req, Request* q) {
  q->set_robot_id(req.get_param_value("robot"));
  q->set_site(req.get_param_value("site"));
  absl::StatusOr<int64_t> since = TimeParam(req, "since");
  if (!since.ok()) return since.status();
  absl::StatusOr<int64_t> until = TimeParam(req, "until");
  if (!until.ok()) return until.status();
  q->set_since_us(*since);
  q->set_until_us(*until);
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<v1::ListHistoryRequest> HistoryListParams(
    const httplib::Request& req) {
  v1::ListHistoryRequest q;
  if (absl::Status range = RangeParams(req, &q); !range.ok()) return range;
  q.set_cause(req.get_param_value("cause"));
  if (req.has_param("labelled")) {
    const std::string labelled = req.get_param_value("labelled");
    if (labelled == "true" || labelled == "1") {
      q.set_labelled(v1::ListHistoryRequest::LABELLED_YES);
    } else if (labelled == "false" || labelled == "0") {
      q.set_labelled(v1::ListHistoryRequest::LABELLED_NO);
    } else if (!labelled.empty()) {
      return absl::InvalidArgumentError(
          absl::StrFormat("labelled \"%s\": want true or false", labelled));
    }
  }
  if (req.has_param("page_size")) {
    uint32_t size = 0;
    if (!absl::SimpleAtoi(req.get_param_value("page_size"), &size)) {
      return absl::InvalidArgumentError("page_size: want a count");
    }
    q.set_page_size(size);
  }
  q.set_page_token(req.get_param_value("page_token"));
  return q;
}

absl::StatusOr<v1::HistorySummaryRequest> HistorySummaryParams(
    const httplib::Request& req) {
  v1::HistorySummaryRequest q;
  if (absl::Status range = RangeParams(req, &q); !range.ok()) return range;
  if (req.has_param("bucket")) {
    absl::StatusOr<uint32_t> bucket =
        BucketParam(req.get_param_value("bucket"));
    if (!bucket.ok()) return bucket.status();
    q.set_bucket_seconds(*bucket);
  }
  const std::string by = req.get_param_value("by");
  if (by == "robot") {
    q.set_by(v1::HistorySummaryRequest::BY_ROBOT);
  } else if (by == "site") {
    q.set_by(v1::HistorySummaryRequest::BY_SITE);
  } else if (by != "cause" && !by.empty()) {
    return absl::InvalidArgumentError(
        absl::StrFormat("by \"%s\": want cause, robot or site", by));
  }
  if (req.has_param("robots")) {
    uint32_t robots = 0;
    if (!absl::SimpleAtoi(req.get_param_value("robots"), &robots) ||
        robots == 0) {
      return absl::InvalidArgumentError(
          absl::StrFormat("robots \"%s\": want a count of 1 or more",
                          req.get_param_value("robots")));
    }
    q.set_robots(robots);
  }
  return q;
}

}  // namespace wentwrong::service
