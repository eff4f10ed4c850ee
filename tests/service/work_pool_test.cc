// WorkPool: work runs off the calling thread, in the order given, and all
// of it before the pool is gone; with no thread, inline.
#include "service/work_pool.h"

#include <sys/resource.h>

#include <algorithm>
#include <atomic>
#include <mutex>
#include <thread>
#include <vector>

#include "gtest/gtest.h"

namespace wentwrong::service {
namespace {

TEST(WorkPoolTest, WithoutThreadsWorkRunsInline) {
  WorkPool pool(0);
  EXPECT_TRUE(pool.inline_only());
  std::thread::id ran_on;
  pool.Run([&] { ran_on = std::this_thread::get_id(); });
  EXPECT_EQ(ran_on, std::this_thread::get_id());
}

TEST(WorkPoolTest, OneThreadRunsWorkInOrderOffTheCaller) {
  std::mutex mu;
  std::vector<int> order;
  std::vector<std::thread::id> threads;
  std::vector<int> nice;
  const int caller_nice = getpriority(PRIO_PROCESS, 0);
  {
    WorkPool pool(1);
    EXPECT_FALSE(pool.inline_only());
    for (int i = 0; i < 100; ++i) {
      pool.Run([&, i] {
        std::lock_guard<std::mutex> lock(mu);
        order.push_back(i);
        threads.push_back(std::this_thread::get_id());
        nice.push_back(getpriority(PRIO_PROCESS, 0));
      });
    }
  }  // the destructor runs what is still queued
  ASSERT_EQ(order.size(), 100u);
  for (int i = 0; i < 100; ++i) {
    EXPECT_EQ(order[i], i);
    EXPECT_NE(threads[i], std::this_thread::get_id());
    // Linux: getpriority(PRIO_PROCESS, 0) is the calling thread's nice.
    EXPECT_EQ(nice[i], std::min(19, caller_nice + WorkPool::kNiceIncrement));
  }
}

TEST(WorkPoolTest, SeveralThreadsRunEveryPiece) {
  std::atomic<int> ran{0};
  {
    WorkPool pool(3);
    for (int i = 0; i < 1000; ++i) pool.Run([&] { ran.fetch_add(1); });
  }
  EXPECT_EQ(ran.load(), 1000);
}

}  // namespace
}  // namespace wentwrong::service
