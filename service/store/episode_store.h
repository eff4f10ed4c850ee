// The episode store: what wentwrongd recorded of the episodes it served and
// what operators said about them (docs/store.md). One interface, two back
// ends chosen by URL: "sqlite:PATH" (an embedded file, WAL) and
// "postgresql://..." (a server several replicas share). No gRPC: the CLI's
// export and promote read it too.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "wentwrong/v1/service.pb.h"

namespace wentwrong::store {

// The schema version this build reads and writes. Opening migrates an older
// store up to it (each step in one transaction); a newer one is refused with
// FailedPrecondition naming both versions.
inline constexpr int kSchemaVersion = 1;

// A listing's filters and page (v1::ListHistoryRequest's meaning).
struct HistoryQuery {
  std::string robot_id;  // empty: any
  std::string site;      // empty: any
  std::string cause;     // latest feedback's cause if labelled, else verdict
  int64_t since_us = 0;  // started at or after
  int64_t until_us = 0;  // started before; 0: no bound
  std::optional<bool> labelled;  // unset: any
  uint32_t page_size = 50;       // 1..kMaxPageSize
  int64_t before_record_id = 0;  // 0: from the newest; else ids below it
};
inline constexpr uint32_t kMaxPageSize = 500;

struct HistoryPage {
  std::vector<v1::HistoryEntry> entries;  // newest (highest record id) first
  int64_t next_before_record_id = 0;      // 0: no more
};

// The latest time a query may name: 9999-12-31 (microseconds since 1970),
// so that no difference of two times overflows.
inline constexpr int64_t kMaxTimeUs = 253'402'300'799'000'000;

// A summary's range, split and bounds (v1::HistorySummaryRequest's
// meaning; SummarizeHistory in history.h fills the defaults and checks the
// flags' limits).
struct SummaryQuery {
  std::string robot_id;               // empty: any
  std::string site;                   // empty: any
  int64_t since_us = 0;               // started at or after
  int64_t until_us = 0;               // started before; more than since_us
  int64_t bucket_us = 3'600'000'000;  // the counts' step, more than 0
  v1::HistorySummaryRequest::By by = v1::HistorySummaryRequest::BY_CAUSE;
  uint32_t robots = 10;        // worst robots listed, at least 1
  uint32_t max_counts = 2000;  // counts answered, at least 1
  // The served verdicts that are no anomaly (each served model set's safe
  // class); UNKNOWN and every other cause is one. Empty: every cause is.
  std::vector<std::string> safe_causes;
};

// One recorded episode as read back.
struct StoredEpisode {
  v1::HistoryEntry entry;
  v1::EpisodeRecord record;
  std::vector<v1::Feedback> feedback;  // oldest first; the last one wins
};

// Thread-safe: every method may be called from any thread; calls are
// serialised on the store's one connection. A method that loses its
// connection returns Unavailable, and the next call connects again.
class EpisodeStore {
 public:
  virtual ~EpisodeStore() = default;

  // "sqlite" or "postgresql".
  virtual std::string_view kind() const = 0;

  // Writes one episode whole in one transaction: a reader sees all of it or
  // none. Returns its record id (increasing). Unavailable when the store
  // cannot be reached; the record is then not written.
  [[nodiscard]] virtual absl::StatusOr<int64_t> Put(
      const v1::EpisodeRecord& record) = 0;

  // `id`: an episode id (its latest recording) or "#<record id>". NotFound
  // naming the id when there is none.
  [[nodiscard]] virtual absl::StatusOr<StoredEpisode> Get(
      std::string_view id) = 0;

  // One page of the listing. InvalidArgument for a page size outside
  // 1..kMaxPageSize.
  [[nodiscard]] virtual absl::StatusOr<HistoryPage> List(
      const HistoryQuery& query) = 0;

  // Adds `feedback` to the recording `record_id` (kept beside the earlier
  // ones; it becomes the episode's label). NotFound when there is no such
  // recording. The caller validates it first (ValidateFeedback).
  [[nodiscard]] virtual absl::Status AddFeedback(
      int64_t record_id, const v1::Feedback& feedback) = 0;

  // Counts over the episodes that started in [since_us, until_us): per
  // bucket and key (ordered so; past max_counts the latest buckets are left
  // out whole and `truncated` set), the `robots` worst robots and the
  // totals (v1::HistorySummaryResponse). InvalidArgument naming the field
  // for an empty range, a bucket or a count below 1.
  [[nodiscard]] virtual absl::StatusOr<v1::HistorySummaryResponse> Summarize(
      const SummaryQuery& query) = 0;

  // Deletes the recordings (and their feedback) that ended before
  // `cutoff_us`; returns how many.
  [[nodiscard]] virtual absl::StatusOr<int64_t> DeleteEndedBefore(
      int64_t cutoff_us) = 0;

  // The schema version the store holds (kSchemaVersion after Open).
  [[nodiscard]] virtual absl::StatusOr<int> SchemaVersion() = 0;
};

// Opens the store `url` names and migrates its schema:
//   sqlite:PATH            a file (created with its folder; WAL journal)
//   postgresql://... or postgres://...  a libpq connection URI
// InvalidArgument for another URL; Unavailable when the store cannot be
// reached or read (a file that is not a database, a server that is down):
// the caller may try again later; FailedPrecondition for a schema newer
// than kSchemaVersion.
[[nodiscard]] absl::StatusOr<std::unique_ptr<EpisodeStore>> OpenEpisodeStore(
    std::string_view url);

// Checks the URL's form only (for flags): InvalidArgument naming it.
[[nodiscard]] absl::Status CheckStoreUrl(std::string_view url);

// The listing line of a record (what Put indexes): ids, tags, times, steps,
// the final identification's cause and the ending; no label.
v1::HistoryEntry SummarizeRecord(const v1::EpisodeRecord& record);

}  // namespace wentwrong::store
