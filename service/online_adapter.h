// --adapt-online: an operator's feedback updates a copy of the served set's
// AROW CRF at once (docs/store.md, "Online adaptation"). Each feedback
// whose cause is one of the served set's classes becomes a job: the
// recorded episode, labelled by the feedback (store::LabelSteps), encoded
// with the set's schema, AROW passes over it from the served crf-arow
// weights (crf::AdaptArowBundle), and the set written as a new version
// with that bundle replaced and everything else as served; then a reload,
// so that new sessions get it. The served version stays on disk (resumed
// streams keep theirs). A new cause name waits for `wentwrong promote`.
#pragma once

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <filesystem>
#include <functional>
#include <mutex>
#include <string>
#include <thread>

#include "absl/base/thread_annotations.h"
#include "absl/status/statusor.h"
#include "service/serving_models.h"
#include "service/store/episode_store.h"

namespace wentwrong::service {

struct OnlineAdapterOptions {
  // The model folder the registry serves (--models).
  std::filesystem::path root = "models";
  // Feedback waiting to be applied; more are logged and not applied
  // (--adapt-queue, default 16).
  int max_pending = 16;
  // AROW passes over the corrected episode at most (default 50).
  int max_passes = 50;
};

// Thread-safe; one worker thread, started by the constructor.
class OnlineAdapter {
 public:
  // `registry` must outlive the adapter; `reload` makes the registry load
  // what was written (the server's Reload).
  OnlineAdapter(OnlineAdapterOptions options, const ModelRegistry* registry,
                std::function<void()> reload);
  OnlineAdapter(const OnlineAdapter&) = delete;
  OnlineAdapter& operator=(const OnlineAdapter&) = delete;
  ~OnlineAdapter();  // Stop()

  // Queues `feedback` on `episode`; never blocks. Over max_pending (or
  // after Stop) it is logged and dropped.
  void Enqueue(const store::StoredEpisode& episode,
               const v1::Feedback& feedback);

  // Finishes the job running, drops the rest (logged), joins. Idempotent.
  void Stop();

  // Versions written so far, and feedback not applied (a new cause, no
  // crf-arow, an episode that does not encode, a full queue).
  uint64_t adapted() const;
  uint64_t skipped() const;

  // One job, on the calling thread: the new version's name, or why not.
  [[nodiscard]] absl::StatusOr<std::string> Adapt(
      const store::StoredEpisode& episode, const v1::Feedback& feedback);

 private:
  struct Job {
    store::StoredEpisode episode;
    v1::Feedback feedback;
  };
  void Loop();

  const OnlineAdapterOptions options_;
  const ModelRegistry* registry_;
  std::function<void()> reload_;
  mutable std::mutex mu_;
  std::condition_variable changed_;
  std::deque<Job> queue_ ABSL_GUARDED_BY(mu_);
  bool stopping_ ABSL_GUARDED_BY(mu_) = false;
  uint64_t adapted_ ABSL_GUARDED_BY(mu_) = 0;
  uint64_t skipped_ ABSL_GUARDED_BY(mu_) = 0;
  std::mutex write_mu_;  // one version written at a time
  std::thread worker_;
};

}  // namespace wentwrong::service
