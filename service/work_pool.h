// A few threads for the work of a stream that is too long for gRPC's
// callback threads: starting a session and identifying a whole history (at
// the first detection and at End). While one stream's work runs here, the
// callback threads go on reading and answering every other stream.
#pragma once

#include <condition_variable>
#include <deque>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

#include "absl/base/thread_annotations.h"

namespace wentwrong::service {

class WorkPool {
 public:
  // How much less the pool's threads weigh with the kernel's scheduler
  // than the callback threads (a nice increment, Linux's per-thread
  // nice): when the cores are short, the steps of other streams go first.
  static constexpr int kNiceIncrement = 5;

  // `threads` (--work-threads) workers; 0: none, Run runs work inline.
  explicit WorkPool(int threads);
  WorkPool(const WorkPool&) = delete;
  WorkPool& operator=(const WorkPool&) = delete;
  // Runs the work still queued, then joins the threads.
  ~WorkPool();

  // Runs `work` on a worker, in the order given, or at once on the calling
  // thread when the pool has no thread. The queue is not bounded here:
  // each stream has at most one piece of work out at a time (its reading
  // waits for it), so the queue holds at most --max-sessions pieces, each a
  // closure of a few pointers.
  void Run(std::function<void()> work);
  bool inline_only() const { return workers_.empty(); }
  size_t queued() const;

 private:
  void Loop();

  mutable std::mutex mu_;
  std::condition_variable wake_;
  std::deque<std::function<void()>> queue_ ABSL_GUARDED_BY(mu_);
  bool stop_ ABSL_GUARDED_BY(mu_) = false;
  std::vector<std::thread> workers_;
};

}  // namespace wentwrong::service
