// The recorder: wentwrongd's bounded queue of finished episodes and the one
// writer thread that puts them into the episode store, so that recording
// never slows a stream (docs/store.md, "Queue"). A stream hands its whole
// record over at its end and goes on; when the store is down or slow,
// records wait in the queue up to its bounds (episodes and bytes) and past
// them are counted as not recorded and logged by episode id, never waited
// for.
#pragma once

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "prometheus/counter.h"
#include "prometheus/family.h"
#include "prometheus/gauge.h"
#include "prometheus/histogram.h"
#include "prometheus/registry.h"
#include "service/store/episode_store.h"
#include "wentwrong/v1/service.pb.h"

namespace wentwrong::store {

struct RecorderOptions {
  // The store (--store; OpenEpisodeStore's URLs).
  std::string url;
  // Most episodes waiting to be written (--store-queue) and most bytes of
  // them (--store-queue-bytes, their encoded size). A record that would
  // pass either is not recorded (reason "queue_full").
  uint32_t queue_episodes = 1000;
  uint64_t queue_bytes = 256ull << 20;
  // Recordings that ended longer ago than this are deleted, at start and
  // every hour (--store-retention, days; 0: kept forever).
  double retention_days = 30;
  // After a failed write or connection the writer waits this long before
  // it tries again (seconds); records keep waiting in the queue meanwhile.
  double retry_seconds = 1;
  // Bounds of a history summary (docs/store.md, "Summary"): the most
  // buckets its range may span (--history-summary-max-buckets; a longer
  // range or a shorter bucket is refused) and the most counts it answers
  // (--history-summary-max-rows; past it the latest buckets are left out),
  // which also bounds the worst robots asked for.
  uint32_t summary_max_buckets = 500;
  uint32_t summary_max_rows = 2000;
  // Where log lines go (wentwrongd: stderr). Null: nowhere.
  std::function<void(const std::string&)> log;
};

// Why a record was not recorded (wentwrong_store_dropped_total{reason}).
inline constexpr char kDropQueueFull[] = "queue_full";
inline constexpr char kDropShutdown[] = "shutdown";
inline constexpr char kDropRejected[] = "rejected";  // the store refused it

// Thread-safe.
class Recorder {
 public:
  // Registers its metrics in `registry`, which must outlive it.
  Recorder(RecorderOptions options, prometheus::Registry& registry);
  Recorder(const Recorder&) = delete;
  Recorder& operator=(const Recorder&) = delete;
  ~Recorder();  // Stop(0)

  // Opens the store and starts the writer. FailedPrecondition (a schema
  // newer than this build's) and InvalidArgument (a bad URL) are returned:
  // the caller should not serve with them. A store that cannot be reached
  // is logged and OK is returned: the writer connects when it can, and
  // records wait in the queue meanwhile.
  [[nodiscard]] absl::Status Start();

  // Hands a finished episode over; never blocks on the store. Over the
  // queue's bounds (or after Stop) it is counted, logged and dropped.
  void Submit(v1::EpisodeRecord record);

  // Waits up to `timeout_s` for the queue to be written; true when empty.
  bool Flush(double timeout_s);

  // Flushes up to `timeout_s`, stops the writer, and counts what is left
  // as not recorded (reason "shutdown"). Idempotent.
  void Stop(double timeout_s);

  // The store once it is open (for history and feedback), else
  // Unavailable naming the URL and the last error.
  [[nodiscard]] absl::StatusOr<std::shared_ptr<EpisodeStore>> store() const;

  // Called by AddFeedback (history.h) with the episode and the feedback
  // just stored, on the calling thread: it must be quick (hand the work
  // to a thread of its own) and thread-safe. Set before serving; empty:
  // none.
  using FeedbackListener =
      std::function<void(const StoredEpisode&, const v1::Feedback&)>;
  void SetFeedbackListener(FeedbackListener listener);
  void NotifyFeedback(const StoredEpisode& episode,
                      const v1::Feedback& feedback) const;
  const RecorderOptions& options() const { return options_; }

  struct Counts {
    uint64_t recorded = 0;
    uint64_t dropped = 0;
    uint64_t failures = 0;  // failed writes and connection attempts
    size_t queued = 0;
  };
  Counts counts() const;

 private:
  void WriteLoop();
  // Connects when not connected; false (and the error kept) on failure.
  bool EnsureOpen() ABSL_LOCKS_EXCLUDED(mu_);
  void Drop(const v1::EpisodeRecord& record, const char* reason,
            const std::string& why);
  void MaybeExpire();
  void Log(const std::string& line) const;
  void UpdateGauges() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  const RecorderOptions options_;
  FeedbackListener feedback_listener_;  // set before serving, then read
  prometheus::Family<prometheus::Counter>& dropped_family_;
  prometheus::Counter& recorded_;
  prometheus::Counter& failures_;
  prometheus::Counter& truncated_;
  prometheus::Gauge& queue_depth_;
  prometheus::Gauge& queue_bytes_;
  prometheus::Gauge& up_;
  prometheus::Histogram& write_seconds_;

  mutable std::mutex mu_;
  std::condition_variable changed_;
  struct Pending {
    v1::EpisodeRecord record;
    uint64_t bytes = 0;
  };
  std::deque<Pending> queue_ ABSL_GUARDED_BY(mu_);
  uint64_t bytes_ ABSL_GUARDED_BY(mu_) = 0;
  bool stop_ ABSL_GUARDED_BY(mu_) = false;
  bool started_ ABSL_GUARDED_BY(mu_) = false;
  std::shared_ptr<EpisodeStore> store_ ABSL_GUARDED_BY(mu_);
  std::string last_error_ ABSL_GUARDED_BY(mu_);
  Counts counts_ ABSL_GUARDED_BY(mu_);
  int64_t next_expiry_us_ = 0;  // writer thread only
  std::thread writer_;
};

}  // namespace wentwrong::store
