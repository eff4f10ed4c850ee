// The hub behind the live dashboard: which episodes are running, what each
// watched episode does step by step, and the fleet's recent
// identifications.
//
// Every session of the server gets its observer through NewObserver(),
// which forwards the metrics hooks to the metrics observer it wraps and
// keeps, per session, a small entry: start time, model set, a step count
// (a relaxed store by the session's own thread), detection and last cause.
// Nothing else happens per step while nobody watches: the session reads
// its watch flag (one relaxed atomic load) and skips OnWatchedStep.
//
// A watcher (one SSE connection) gets a bounded queue of events. While an
// episode has watchers its steps are turned into JSON once per step and
// queued to each. A full queue drops further step events and counts them;
// the watcher's next read delivers a "missed" event with that count where
// the gap is, so nothing disappears silently. Identification and end
// events are always queued (a session makes at most two identifications).
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/statusor.h"
#include "service/session.h"
#include "wentwrong/v1/service.pb.h"

namespace wentwrong::service {

// Limits of the feed; each is a wentwrongd flag (docs/dashboard.md).
struct EpisodeFeedOptions {
  // Most watchers (event streams) open at once over all episodes
  // (--dashboard-max-watchers); more are refused with ResourceExhausted.
  // Each holds one HTTP worker thread while it is open.
  uint32_t max_watchers = 16;
  // Most step events queued for one watcher (--dashboard-queue); beyond it
  // steps are counted as missed until the watcher reads.
  uint32_t queue_length = 1024;
  // How many recent identifications the fleet view keeps
  // (--dashboard-recent).
  uint32_t recent_identifications = 100;
};

// One server-sent event: its type and its data (one line of JSON).
struct FeedEvent {
  // "snapshot", "step", "identification", "missed" or "end".
  std::string type;
  std::shared_ptr<const std::string> data;
};

// One running session as the dashboard lists it.
struct ActiveEpisode {
  uint64_t session = 0;  // the feed's serial number of the session
  std::string episode_id;
  std::string model_set;
  std::string model_version;
  int64_t started_unix_ms = 0;
  uint32_t steps = 0;
  bool detected = false;
  std::string cause;  // of the last identification; empty before one
  uint32_t watchers = 0;
};

class EpisodeFeed;

// One watcher of one episode: a bounded queue filled by the session's
// thread and read by the watcher's. Destroying it stops the watching (the
// session's flag drops when it was the last watcher). Thread-safe.
class FeedWatcher {
 public:
  FeedWatcher(const FeedWatcher&) = delete;
  FeedWatcher& operator=(const FeedWatcher&) = delete;
  ~FeedWatcher();

  // Waits up to `timeout` for events and moves every queued one into
  // `out` (the snapshot comes first; a "missed" event stands where step
  // events were dropped). Returns false once the "end" event has been
  // delivered (the session closed or the feed shut down) and nothing is
  // left: the watcher is done.
  bool Next(std::chrono::milliseconds timeout, std::vector<FeedEvent>* out);

  // The session watched (its feed serial number).
  uint64_t session() const { return session_; }

 private:
  friend class EpisodeFeed;
  struct Queue;
  struct Entry;
  FeedWatcher(EpisodeFeed* feed, std::shared_ptr<Entry> entry,
              std::shared_ptr<Queue> queue, uint64_t session);

  EpisodeFeed* const feed_;
  const std::shared_ptr<Entry> entry_;
  const std::shared_ptr<Queue> queue_;
  const uint64_t session_;
};

class EpisodeFeed {
 public:
  explicit EpisodeFeed(EpisodeFeedOptions options = {});
  EpisodeFeed(const EpisodeFeed&) = delete;
  EpisodeFeed& operator=(const EpisodeFeed&) = delete;
  ~EpisodeFeed();  // Shutdown(); watchers must be gone before

  // An observer for one session that reports to this feed and forwards
  // OnStep, OnRefused, OnDetection and OnIdentification to `inner` (may be
  // null). It serves one session at a time and must outlive it; the feed
  // must outlive the observer.
  std::unique_ptr<SessionObserver> NewObserver(
      std::unique_ptr<SessionObserver> inner);

  // Starts watching the newest running session of `episode_id`. Its first
  // event is a snapshot of the session. NotFound when no session of that
  // episode runs; ResourceExhausted naming --dashboard-max-watchers when
  // that many watchers are open; Unavailable after Shutdown.
  [[nodiscard]] absl::StatusOr<std::unique_ptr<FeedWatcher>> Watch(
      const std::string& episode_id);

  // The running sessions, oldest first.
  std::vector<ActiveEpisode> Active() const;
  // {"episodes":[...]} of Active().
  std::string ActiveJson() const;
  // {"identifications":[...]}: the most recent --dashboard-recent
  // identifications over every session, newest first.
  std::string RecentJson() const;

  // Ends every watcher ("end" event) and refuses new ones. Idempotent.
  void Shutdown();

  uint32_t watchers() const { return watchers_.load(); }
  const EpisodeFeedOptions& options() const { return options_; }

 private:
  friend class FeedWatcher;
  class Observer;
  using Entry = FeedWatcher::Entry;
  using Queue = FeedWatcher::Queue;

  std::shared_ptr<Entry> Open(const v1::SessionInfo& info);
  void Close(const std::shared_ptr<Entry>& entry);
  void Identified(const std::shared_ptr<Entry>& entry,
                  const v1::Identification& id);
  void Unwatch(const std::shared_ptr<Entry>& entry,
               const std::shared_ptr<Queue>& queue);

  const EpisodeFeedOptions options_;
  std::atomic<uint32_t> watchers_{0};

  mutable std::mutex mu_;
  bool shut_down_ ABSL_GUARDED_BY(mu_) = false;
  uint64_t next_session_ ABSL_GUARDED_BY(mu_) = 1;
  std::map<uint64_t, std::shared_ptr<Entry>> active_ ABSL_GUARDED_BY(mu_);
  std::deque<std::string> recent_ ABSL_GUARDED_BY(mu_);  // JSON, newest first
};

}  // namespace wentwrong::service
