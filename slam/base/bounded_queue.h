// BoundedQueue: a fixed-capacity queue between two threads that drops the oldest item when full.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <deque>
#include <mutex>
#include <optional>

namespace fathom {

// Joins two pipeline stages (capture → tracking, tracking → writer, ...). Push never blocks:
// when the queue holds `capacity` items the oldest is discarded and counted, so a slow consumer
// costs frames, never latency upstream. Pop waits up to a timeout. Close wakes every waiter;
// after it Push is refused and Pop drains what is left, then returns nothing.
// Any thread. The deque's storage is reused once it has grown to capacity.
template <typename T>
class BoundedQueue {
 public:
  explicit BoundedQueue(size_t capacity) : capacity_(capacity == 0 ? 1 : capacity) {}

  // Adds `item`; returns false if the queue was closed (the item is dropped, not counted).
  bool Push(T item) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (closed_) return false;
      if (items_.size() >= capacity_) {
        items_.pop_front();
        ++dropped_;
      }
      items_.push_back(std::move(item));
      ++pushed_;
      if (items_.size() > high_water_) high_water_ = items_.size();
    }
    ready_.notify_one();
    return true;
  }

  // The oldest item, waiting up to `timeout`; nothing on timeout or once closed and empty.
  std::optional<T> Pop(std::chrono::milliseconds timeout) {
    std::unique_lock<std::mutex> lock(mutex_);
    if (!ready_.wait_for(lock, timeout, [this] { return !items_.empty() || closed_; })) {
      return std::nullopt;
    }
    if (items_.empty()) return std::nullopt;
    T item = std::move(items_.front());
    items_.pop_front();
    return item;
  }

  // The oldest item if there is one, without waiting.
  std::optional<T> TryPop() { return Pop(std::chrono::milliseconds(0)); }

  void Close() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      closed_ = true;
    }
    ready_.notify_all();
  }

  struct Stats {
    size_t depth = 0;       // items waiting now
    size_t high_water = 0;  // largest depth seen
    uint64_t pushed = 0;
    uint64_t dropped = 0;  // discarded because the queue was full
  };
  Stats stats() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return {items_.size(), high_water_, pushed_, dropped_};
  }
  size_t capacity() const { return capacity_; }
  bool closed() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return closed_;
  }

 private:
  const size_t capacity_;
  mutable std::mutex mutex_;
  std::condition_variable ready_;
  std::deque<T> items_;
  bool closed_ = false;
  size_t high_water_ = 0;
  uint64_t pushed_ = 0;
  uint64_t dropped_ = 0;
};

}  // namespace fathom
