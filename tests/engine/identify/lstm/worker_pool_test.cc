// The trainer's thread pool: every task runs once, on its fixed worker.
#include "engine/identify/lstm/worker_pool.h"

#include <gtest/gtest.h>

#include <atomic>
#include <vector>

namespace wentwrong::lstm {
namespace {

TEST(WorkerPoolTest, RunsEveryTaskOnceOnItsWorker) {
  for (int threads : {1, 2, 3}) {
    WorkerPool pool(threads);
    EXPECT_EQ(pool.threads(), threads);
    for (int round = 0; round < 50; ++round) {
      const int tasks = round % 7;
      std::vector<std::atomic<int>> runs(tasks);
      std::vector<int> worker_of(tasks, -1);
      pool.Run(tasks, [&](int task, int worker) {
        ++runs[task];
        worker_of[task] = worker;
      });
      for (int k = 0; k < tasks; ++k) {
        EXPECT_EQ(runs[k].load(), 1) << "task " << k;
        if (tasks > 1) {
          EXPECT_EQ(worker_of[k], k % threads);
        }
      }
    }
  }
}

TEST(WorkerPoolTest, NonPositiveThreadCountMeansOne) {
  WorkerPool pool(0);
  EXPECT_EQ(pool.threads(), 1);
  int sum = 0;
  pool.Run(4, [&](int task, int worker) { sum += task + worker; });
  EXPECT_EQ(sum, 6);
}

}  // namespace
}  // namespace wentwrong::lstm
