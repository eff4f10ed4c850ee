// A tiny fixed pool of worker threads for the trainer's data-parallel loops.
#pragma once

#include <condition_variable>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

namespace wentwrong::lstm {

// Runs batches of independent tasks on `threads` threads (the caller's thread
// is one of them). Task k always runs on worker k % threads, so a task's
// worker index is a pure function of k and the thread count. Not reentrant:
// one Run at a time.
class WorkerPool {
 public:
  // Starts threads - 1 helper threads (threads < 1 counts as 1).
  explicit WorkerPool(int threads);
  // Stops and joins the helpers.
  ~WorkerPool();
  WorkerPool(const WorkerPool&) = delete;
  WorkerPool& operator=(const WorkerPool&) = delete;

  int threads() const { return threads_; }

  // Calls fn(task, worker) for every task in [0, tasks) and returns when all
  // calls have returned.
  void Run(int tasks, const std::function<void(int task, int worker)>& fn);

 private:
  void Loop(int worker);
  void RunShare(int worker);

  const int threads_;
  std::vector<std::thread> helpers_;
  std::mutex mu_;
  std::condition_variable wake_;
  std::condition_variable done_;
  const std::function<void(int, int)>* fn_ = nullptr;  // guarded by mu_
  int tasks_ = 0;                                      // guarded by mu_
  long generation_ = 0;                                // guarded by mu_
  int pending_ = 0;                                    // guarded by mu_
  bool stop_ = false;                                  // guarded by mu_
};

}  // namespace wentwrong::lstm
