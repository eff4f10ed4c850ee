#include "service/store/recorder.h"

#include <chrono>
#include <utility>

#include "absl/strings/str_format.h"

namespace wentwrong::store {
namespace {

int64_t NowUs() {
  return std::chrono::duration_cast<std::chrono::microseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

std::string Name(const v1::EpisodeRecord& record) {
  std::string name =
      absl::StrFormat("episode \"%s\"", record.start().episode_id());
  if (!record.start().robot_id().empty()) {
    absl::StrAppendFormat(&name, " of robot \"%s\"", record.start().robot_id());
  }
  return name;
}

constexpr int64_t kExpiryPeriodUs = 3600LL * 1'000'000;

}  // namespace

Recorder::Recorder(RecorderOptions options, prometheus::Registry& registry)
    : options_(std::move(options)),
      dropped_family_(prometheus::BuildCounter()
                          .Name("wentwrong_store_dropped_total")
                          .Help("Episodes not recorded, by reason: queue_full "
                                "(the store was down or slow and the queue "
                                "full), shutdown (left in the queue at exit), "
                                "rejected (the store refused the record)")
                          .Register(registry)),
      recorded_(prometheus::BuildCounter()
                    .Name("wentwrong_store_recorded_total")
                    .Help("Episodes written to the episode store")
                    .Register(registry)
                    .Add({})),
      failures_(prometheus::BuildCounter()
                    .Name("wentwrong_store_failures_total")
                    .Help("Failed writes and connection attempts of the "
                          "episode store (each retried)")
                    .Register(registry)
                    .Add({})),
      truncated_(prometheus::BuildCounter()
                     .Name("wentwrong_store_truncated_total")
                     .Help("Episodes recorded truncated at "
                           "--store-max-episode-bytes")
                     .Register(registry)
                     .Add({})),
      queue_depth_(prometheus::BuildGauge()
                       .Name("wentwrong_store_queue_depth")
                       .Help("Episodes waiting to be written")
                       .Register(registry)
                       .Add({})),
      queue_bytes_(prometheus::BuildGauge()
                       .Name("wentwrong_store_queue_bytes")
                       .Help("Bytes of the episodes waiting to be written")
                       .Register(registry)
                       .Add({})),
      up_(prometheus::BuildGauge()
              .Name("wentwrong_store_up")
              .Help("1 while the last write or connection to the episode "
                    "store succeeded")
              .Register(registry)
              .Add({})),
      write_seconds_(prometheus::BuildHistogram()
                         .Name("wentwrong_store_write_seconds")
                         .Help("Time to write one episode to the store")
                         .Register(registry)
                         .Add({}, prometheus::Histogram::BucketBoundaries{
                                      0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025,
                                      0.05, 0.1, 0.25, 0.5, 1, 2.5, 5})) {
  for (const char* reason : {kDropQueueFull, kDropShutdown, kDropRejected}) {
    dropped_family_.Add({{"reason", reason}});
  }
}

Recorder::~Recorder() { Stop(0); }

absl::Status Recorder::Start() {
  if (absl::Status status = CheckStoreUrl(options_.url); !status.ok()) {
    return status;
  }
  absl::StatusOr<std::unique_ptr<EpisodeStore>> store =
      OpenEpisodeStore(options_.url);
  if (!store.ok() && !absl::IsUnavailable(store.status())) {
    return store.status();
  }
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (started_) return absl::FailedPreconditionError("started twice");
    started_ = true;
    if (store.ok()) {
      store_ = *std::move(store);
      up_.Set(1);
    } else {
      last_error_ = std::string(store.status().message());
      counts_.failures++;
      failures_.Increment();
    }
  }
  if (!store.ok()) {
    Log(absl::StrFormat(
        "episode store not reachable, recording waits for it (up to "
        "--store-queue): %s",
        store.status().message()));
  }
  writer_ = std::thread([this] { WriteLoop(); });
  return absl::OkStatus();
}

void Recorder::Submit(v1::EpisodeRecord record) {
  const uint64_t bytes = record.ByteSizeLong();
  if (record.truncated()) truncated_.Increment();
  std::string why;
  const char* reason = kDropQueueFull;
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (stop_ || !started_) {
      reason = kDropShutdown;
      why = "the recorder is stopped";
    } else if (queue_.size() >= options_.queue_episodes ||
               bytes_ + bytes > options_.queue_bytes) {
      why = absl::StrFormat(
          "the queue is full (%d episodes, %d bytes; --store-queue %d, "
          "--store-queue-bytes %d)%s",
          queue_.size(), bytes_, options_.queue_episodes, options_.queue_bytes,
          last_error_.empty() ? "" : "; the store: " + last_error_);
    } else {
      bytes_ += bytes;
      queue_.push_back(Pending{std::move(record), bytes});
      UpdateGauges();
    }
  }
  if (!why.empty()) {
    Drop(record, reason, why);
    return;
  }
  changed_.notify_all();
}

void Recorder::Drop(const v1::EpisodeRecord& record, const char* reason,
                    const std::string& why) {
  dropped_family_.Add({{"reason", reason}}).Increment();
  {
    std::lock_guard<std::mutex> lock(mu_);
    counts_.dropped++;
  }
  Log(absl::StrFormat("%s not recorded (%s): %s", Name(record), reason, why));
}

bool Recorder::Flush(double timeout_s) {
  std::unique_lock<std::mutex> lock(mu_);
  return changed_.wait_for(
      lock, std::chrono::duration<double>(std::max(0.0, timeout_s)),
      [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return queue_.empty(); });
}

void Recorder::Stop(double timeout_s) {
  (void)Flush(timeout_s);
  std::deque<Pending> left;
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (stop_) return;
    stop_ = true;
  }
  changed_.notify_all();
  if (writer_.joinable()) writer_.join();
  {
    std::lock_guard<std::mutex> lock(mu_);
    left.swap(queue_);
    bytes_ = 0;
    UpdateGauges();
  }
  for (const Pending& pending : left) {
    Drop(pending.record, kDropShutdown,
         "wentwrongd stopped before the store took it");
  }
}

absl::StatusOr<std::shared_ptr<EpisodeStore>> Recorder::store() const {
  std::lock_guard<std::mutex> lock(mu_);
  if (store_ != nullptr) return store_;
  return absl::UnavailableError(
      absl::StrFormat("the episode store %s is not reachable%s", options_.url,
                      last_error_.empty() ? "" : ": " + last_error_));
}

Recorder::Counts Recorder::counts() const {
  std::lock_guard<std::mutex> lock(mu_);
  Counts counts = counts_;
  counts.queued = queue_.size();
  return counts;
}

void Recorder::Log(const std::string& line) const {
  if (options_.log) options_.log(line);
}

void Recorder::UpdateGauges() {
  queue_depth_.Set(static_cast<double>(queue_.size()));
  queue_bytes_.Set(static_cast<double>(bytes_));
}

bool Recorder::EnsureOpen() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (store_ != nullptr) return true;
  }
  absl::StatusOr<std::unique_ptr<EpisodeStore>> store =
      OpenEpisodeStore(options_.url);
  bool news = false;
  const std::string kind(store.ok() ? (*store)->kind() : "");
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (store.ok()) {
      store_ = *std::move(store);
      last_error_.clear();
      up_.Set(1);
    } else {
      counts_.failures++;
      failures_.Increment();
      news = store.status().message() != last_error_;
      last_error_ = std::string(store.status().message());
    }
  }
  if (store.ok()) {
    Log("episode store (" + kind + ") reachable, recording");
    return true;
  }
  if (news) {
    Log(absl::StrFormat("episode store not reachable, retrying every %g s: %s",
                        options_.retry_seconds, store.status().message()));
  }
  return false;
}

void Recorder::MaybeExpire() {
  if (options_.retention_days <= 0) return;
  const int64_t now = NowUs();
  if (now < next_expiry_us_) return;
  absl::StatusOr<std::shared_ptr<EpisodeStore>> store = this->store();
  if (!store.ok()) return;
  const int64_t cutoff =
      now - static_cast<int64_t>(options_.retention_days * 86400.0 * 1e6);
  absl::StatusOr<int64_t> deleted = (*store)->DeleteEndedBefore(cutoff);
  if (!deleted.ok()) return;  // tried again at the next write
  next_expiry_us_ = now + kExpiryPeriodUs;
  if (*deleted > 0) {
    Log(absl::StrFormat(
        "deleted %d recorded episodes older than %g days (--store-retention)",
        *deleted, options_.retention_days));
  }
}

void Recorder::WriteLoop() {
  const auto retry = std::chrono::duration<double>(options_.retry_seconds);
  std::unique_lock<std::mutex> lock(mu_);
  while (true) {
    changed_.wait(lock, [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
      return stop_ || !queue_.empty();
    });
    if (stop_) return;
    lock.unlock();
    bool ok = EnsureOpen();
    if (ok) MaybeExpire();
    lock.lock();
    if (!ok) {
      up_.Set(0);
      changed_.wait_for(
          lock, retry,
          [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) { return stop_; });
      continue;
    }
    std::shared_ptr<EpisodeStore> store = store_;
    // The front stays queued (counted, and flushed at Stop) until written.
    const v1::EpisodeRecord* record = &queue_.front().record;
    lock.unlock();
    const auto begin = std::chrono::steady_clock::now();
    absl::StatusOr<int64_t> id = store->Put(*record);
    write_seconds_.Observe(
        std::chrono::duration<double>(std::chrono::steady_clock::now() - begin)
            .count());
    lock.lock();
    if (id.ok()) {
      up_.Set(1);
      counts_.recorded++;
      recorded_.Increment();
      bytes_ -= queue_.front().bytes;
      queue_.pop_front();
      last_error_.clear();
      UpdateGauges();
      changed_.notify_all();
      continue;
    }
    counts_.failures++;
    failures_.Increment();
    const std::string error(id.status().message());
    if (!absl::IsUnavailable(id.status())) {
      // The store is up and refused this record: writing it again would
      // fail again.
      Pending refused = std::move(queue_.front());
      bytes_ -= refused.bytes;
      queue_.pop_front();
      UpdateGauges();
      changed_.notify_all();
      lock.unlock();
      Drop(refused.record, kDropRejected, error);
      lock.lock();
      continue;
    }
    up_.Set(0);
    const bool news = error != last_error_;
    last_error_ = error;
    lock.unlock();
    if (news) {
      Log(absl::StrFormat(
          "episode store write failed, retrying every %g s (%d episodes "
          "wait): %s",
          options_.retry_seconds, counts().queued, error));
    }
    lock.lock();
    changed_.wait_for(lock, retry, [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
      return stop_;
    });
  }
}

void Recorder::SetFeedbackListener(FeedbackListener listener) {
  feedback_listener_ = std::move(listener);
}

void Recorder::NotifyFeedback(const StoredEpisode& episode,
                              const v1::Feedback& feedback) const {
  if (feedback_listener_) feedback_listener_(episode, feedback);
}

}  // namespace wentwrong::store
