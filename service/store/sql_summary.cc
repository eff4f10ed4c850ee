// EpisodeStore::Summarize in SQL both back ends run: three grouped reads
// of `episodes` (counts per bucket and key, the worst robots, the totals),
// each bounded by its LIMIT, so that the answer's size does not grow with
// the store.
#include "service/store/sql_summary.h"

#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace wentwrong::store {
namespace {

// The WHERE clause of the range and filters with its parameters ($1 since,
// $2 until, then robot and site when set).
struct Filter {
  std::string where;
  std::vector<SqlValue> params;
};

Filter RangeFilter(const SummaryQuery& q) {
  Filter f;
  f.where = "started_at_us >= $1 AND started_at_us < $2";
  f.params = {SqlValue::Int(q.since_us), SqlValue::Int(q.until_us)};
  if (!q.robot_id.empty()) {
    f.params.push_back(SqlValue::Text(q.robot_id));
    absl::StrAppend(&f.where, " AND robot_id = $", f.params.size());
  }
  if (!q.site.empty()) {
    f.params.push_back(SqlValue::Text(q.site));
    absl::StrAppend(&f.where, " AND site = $", f.params.size());
  }
  return f;
}

// 1 for an anomalous episode (served UNKNOWN or a cause not safe), else 0;
// the safe causes are appended to `params`.
std::string AnomalousExpr(const SummaryQuery& q,
                          std::vector<SqlValue>* params) {
  std::string safe;
  for (const std::string& cause : q.safe_causes) {
    params->push_back(SqlValue::Text(cause));
    absl::StrAppend(&safe, safe.empty() ? "" : ", ", "$", params->size());
  }
  return absl::StrCat(
      "CASE WHEN unknown <> 0 OR (cause <> ''",
      safe.empty() ? "" : absl::StrCat(" AND cause NOT IN (", safe, ")"),
      ") THEN 1 ELSE 0 END");
}

// Labelled with another cause than the served one.
constexpr char kCorrected[] =
    "CASE WHEN label_cause IS NOT NULL AND (unknown <> 0 OR label_cause <> "
    "cause) THEN 1 ELSE 0 END";
constexpr char kWaiting[] = "CASE WHEN label_cause IS NULL THEN 1 ELSE 0 END";
constexpr char kLabelled[] =
    "CASE WHEN label_cause IS NOT NULL THEN 1 ELSE 0 END";

std::string Sum(const std::string& expr) {
  return absl::StrCat("CAST(COALESCE(SUM(", expr, "), 0) AS BIGINT)");
}

const char* KeyExpr(v1::HistorySummaryRequest::By by) {
  switch (by) {
    case v1::HistorySummaryRequest::BY_ROBOT:
      return "robot_id";
    case v1::HistorySummaryRequest::BY_SITE:
      return "site";
    default:
      return "COALESCE(label_cause, cause)";
  }
}

uint32_t Count(const SqlValue& v) { return static_cast<uint32_t>(v.AsInt()); }

absl::Status ReadCounts(SqlExecutor& exec, const SummaryQuery& q,
                        v1::HistorySummaryResponse* out) {
  Filter f = RangeFilter(q);
  f.params.push_back(SqlValue::Int(q.bucket_us));
  const std::string bucket =
      absl::StrCat("(started_at_us - CAST($1 AS BIGINT)) / CAST($",
                   f.params.size(), " AS BIGINT)");
  // One more than asked says whether there are more.
  absl::StatusOr<std::vector<SqlRow>> rows = exec.Exec(
      absl::StrCat("SELECT ", bucket, " AS b, ", KeyExpr(q.by),
                   " AS k, COUNT(*) FROM episodes WHERE ", f.where,
                   " GROUP BY b, k ORDER BY b, k LIMIT ", q.max_counts + 1),
      f.params);
  if (!rows.ok()) return rows.status();
  if (rows->size() > q.max_counts) {
    // The last bucket read may lack keys: left out with the rest.
    out->set_truncated(true);
    const int64_t cut = (*rows)[q.max_counts][0].AsInt();
    while (!rows->empty() && rows->back()[0].AsInt() >= cut) rows->pop_back();
  }
  for (const SqlRow& row : *rows) {
    v1::HistorySummaryResponse::Count* c = out->add_counts();
    c->set_bucket_start_us(q.since_us + row[0].AsInt() * q.bucket_us);
    c->set_key(row[1].AsText());
    c->set_episodes(Count(row[2]));
  }
  return absl::OkStatus();
}

absl::Status ReadRobots(SqlExecutor& exec, const SummaryQuery& q,
                        v1::HistorySummaryResponse* out) {
  Filter f = RangeFilter(q);
  const std::string anomalous = AnomalousExpr(q, &f.params);
  absl::StatusOr<std::vector<SqlRow>> rows = exec.Exec(
      absl::StrCat("SELECT robot_id, COUNT(*) AS n, ", Sum(anomalous),
                   " AS a, ", Sum(kCorrected), " AS c, ", Sum(kWaiting),
                   " FROM episodes WHERE ", f.where,
                   " GROUP BY robot_id ORDER BY a DESC, c DESC, n DESC, "
                   "robot_id LIMIT ",
                   q.robots),
      f.params);
  if (!rows.ok()) return rows.status();
  for (const SqlRow& row : *rows) {
    v1::HistorySummaryResponse::Robot* r = out->add_worst_robots();
    r->set_robot_id(row[0].AsText());
    r->set_episodes(Count(row[1]));
    r->set_anomalous(Count(row[2]));
    r->set_corrected(Count(row[3]));
    r->set_waiting(Count(row[4]));
  }
  return absl::OkStatus();
}

absl::Status ReadTotals(SqlExecutor& exec, const SummaryQuery& q,
                        v1::HistorySummaryResponse* out) {
  Filter f = RangeFilter(q);
  const std::string anomalous = AnomalousExpr(q, &f.params);
  absl::StatusOr<std::vector<SqlRow>> rows =
      exec.Exec(absl::StrCat("SELECT COUNT(*), ", Sum(anomalous), ", ",
                             Sum(kLabelled), ", ", Sum(kCorrected), ", ",
                             Sum(kWaiting), " FROM episodes WHERE ", f.where),
                f.params);
  if (!rows.ok()) return rows.status();
  if (rows->empty()) return absl::InternalError("COUNT gave no row");
  const SqlRow& row = (*rows)[0];
  out->set_episodes(Count(row[0]));
  out->set_anomalous(Count(row[1]));
  out->set_labelled(Count(row[2]));
  out->set_corrected(Count(row[3]));
  out->set_waiting(Count(row[4]));
  return absl::OkStatus();
}

}  // namespace

absl::Status CheckSummaryQuery(const SummaryQuery& q) {
  if (q.until_us <= q.since_us) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "since %d us: not before until (%d us)", q.since_us, q.until_us));
  }
  if (q.bucket_us < 1) {
    return absl::InvalidArgumentError(
        absl::StrFormat("bucket %d us: want more than 0", q.bucket_us));
  }
  if (q.robots < 1) return absl::InvalidArgumentError("robots: want 1 or more");
  if (q.max_counts < 1) {
    return absl::InvalidArgumentError("max_counts: want 1 or more");
  }
  return absl::OkStatus();
}

absl::StatusOr<v1::HistorySummaryResponse> RunSummary(SqlExecutor& exec,
                                                      const SummaryQuery& q) {
  v1::HistorySummaryResponse out;
  out.set_since_us(q.since_us);
  out.set_until_us(q.until_us);
  out.set_bucket_seconds(static_cast<uint32_t>(q.bucket_us / 1'000'000));
  for (auto* read : {&ReadCounts, &ReadRobots, &ReadTotals}) {
    if (absl::Status s = read(exec, q, &out); !s.ok()) return s;
  }
  return out;
}

}  // namespace wentwrong::store
