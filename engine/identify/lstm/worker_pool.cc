#include "engine/identify/lstm/worker_pool.h"

#include <algorithm>

namespace wentwrong::lstm {

WorkerPool::WorkerPool(int threads) : threads_(std::max(1, threads)) {
  for (int w = 1; w < threads_; ++w) {
    helpers_.emplace_back([this, w] { Loop(w); });
  }
}

WorkerPool::~WorkerPool() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stop_ = true;
  }
  wake_.notify_all();
  for (std::thread& t : helpers_) t.join();
}

void WorkerPool::RunShare(int worker) {
  for (int task = worker; task < tasks_; task += threads_) {
    (*fn_)(task, worker);
  }
}

void WorkerPool::Run(int tasks,
                     const std::function<void(int task, int worker)>& fn) {
  if (threads_ == 1 || tasks <= 1) {
    for (int task = 0; task < tasks; ++task) fn(task, task % threads_);
    return;
  }
  {
    std::lock_guard<std::mutex> lock(mu_);
    fn_ = &fn;
    tasks_ = tasks;
    pending_ = threads_ - 1;
    ++generation_;
  }
  wake_.notify_all();
  RunShare(0);
  std::unique_lock<std::mutex> lock(mu_);
  done_.wait(lock, [this] { return pending_ == 0; });
  fn_ = nullptr;
}

void WorkerPool::Loop(int worker) {
  long seen = 0;
  while (true) {
    {
      std::unique_lock<std::mutex> lock(mu_);
      wake_.wait(lock, [&] { return stop_ || generation_ != seen; });
      if (stop_) return;
      seen = generation_;
    }
    RunShare(worker);
    {
      std::lock_guard<std::mutex> lock(mu_);
      --pending_;
    }
    done_.notify_one();
  }
}

}  // namespace wentwrong::lstm
