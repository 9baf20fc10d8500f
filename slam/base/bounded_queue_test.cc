#include "slam/base/bounded_queue.h"

#include <gtest/gtest.h>

#include <atomic>
#include <thread>
#include <vector>

namespace fathom {
namespace {

using std::chrono::milliseconds;

TEST(BoundedQueueTest, DropsOldestWhenFullAndCounts) {
  BoundedQueue<int> q(3);
  for (int i = 0; i < 5; ++i) EXPECT_TRUE(q.Push(i));
  const auto s = q.stats();
  EXPECT_EQ(s.depth, 3u);
  EXPECT_EQ(s.dropped, 2u);
  EXPECT_EQ(s.pushed, 5u);
  EXPECT_EQ(s.high_water, 3u);
  EXPECT_EQ(*q.TryPop(), 2);  // 0 and 1 were the oldest
  EXPECT_EQ(*q.TryPop(), 3);
  EXPECT_EQ(*q.TryPop(), 4);
  EXPECT_FALSE(q.TryPop().has_value());
}

TEST(BoundedQueueTest, PopTimesOutWhenEmpty) {
  BoundedQueue<int> q(2);
  EXPECT_FALSE(q.Pop(milliseconds(5)).has_value());
}

TEST(BoundedQueueTest, CloseWakesWaitersAndDrains) {
  BoundedQueue<int> q(4);
  q.Push(7);
  std::atomic<int> got{-1};
  std::thread waiter([&] {
    auto a = q.Pop(milliseconds(1000));
    auto b = q.Pop(milliseconds(60000));  // must return once closed, not after a minute
    got = (a ? *a : -2) * 10 + (b ? 1 : 0);
  });
  std::this_thread::sleep_for(milliseconds(20));
  q.Close();
  waiter.join();
  EXPECT_EQ(got.load(), 70);
  EXPECT_FALSE(q.Push(1));
  EXPECT_TRUE(q.closed());
}

TEST(BoundedQueueTest, ProducerConsumerKeepsOrderAndAccountsForEveryItem) {
  BoundedQueue<int> q(8);
  constexpr int kItems = 20000;
  std::vector<int> received;
  std::thread consumer([&] {
    while (auto item = q.Pop(milliseconds(200))) received.push_back(*item);
  });
  for (int i = 0; i < kItems; ++i) q.Push(i);
  q.Close();
  consumer.join();
  for (size_t i = 1; i < received.size(); ++i) ASSERT_LT(received[i - 1], received[i]);
  EXPECT_EQ(received.size() + q.stats().dropped, static_cast<size_t>(kItems));
}

}  // namespace
}  // namespace fathom
