// CaptureStats: the thread-safe counters and trigger-skew percentiles every backend keeps.
#pragma once

#include "drivers/camera/stereo_source.h"

#include <array>
#include <atomic>
#include <cstdint>
#include <mutex>

namespace fathom {

// A fixed-size histogram of microsecond durations: 1 µs bins up to 2 ms, then 50 µs bins up to
// 100 ms, then one overflow bin. Adding never allocates. Not thread-safe by itself.
class MicrosecondHistogram {
 public:
  void Add(double us);
  void Clear();
  uint64_t count() const { return count_; }
  double max_us() const { return max_us_; }
  // The q-quantile (0..1), interpolated to the middle of its bin; 0 when empty.
  double Quantile(double q) const;

 private:
  static constexpr int kFineBins = 2000;    // [0, 2000) µs by 1 µs
  static constexpr int kCoarseBins = 1960;  // [2, 100) ms by 50 µs
  static constexpr int kBins = kFineBins + kCoarseBins + 1;
  static int BinOf(double us);
  static double BinMid(int bin);
  std::array<uint32_t, kBins> bins_{};
  uint64_t count_ = 0;
  double max_us_ = 0.0;
};

// The counters of CaptureCounters, updated from the capture thread and read from anywhere.
class CaptureStats {
 public:
  void Reset();
  void AddTrigger(double skew_us);
  void AddPair(int64_t now_ns);
  void AddIncomplete() { Drop(&incomplete_); }
  void AddMissing() { Drop(&missing_); }
  void AddQueueFull() { Drop(&queue_full_); }
  void AddTimeout() { timeouts_.fetch_add(1, std::memory_order_relaxed); }
  void AddDisconnect() { disconnects_.fetch_add(1, std::memory_order_relaxed); }
  void AddReconnect() { reconnects_.fetch_add(1, std::memory_order_relaxed); }
  void AddResync() { resyncs_.fetch_add(1, std::memory_order_relaxed); }
  // For backends that drop a pair for another reason (counted only in `dropped`).
  void AddDropped() { dropped_.fetch_add(1, std::memory_order_relaxed); }
  // The capture thread reports its CPU time (ThreadCpuNowNs) now and then.
  void SetCaptureCpuNs(int64_t ns) { capture_cpu_ns_.store(ns, std::memory_order_relaxed); }

  CaptureCounters Snapshot() const;

 private:
  void Drop(std::atomic<uint64_t>* reason) {
    reason->fetch_add(1, std::memory_order_relaxed);
    dropped_.fetch_add(1, std::memory_order_relaxed);
  }
  std::atomic<uint64_t> triggers_{0}, pairs_{0}, dropped_{0}, incomplete_{0}, missing_{0},
      queue_full_{0}, timeouts_{0}, disconnects_{0}, reconnects_{0}, resyncs_{0};
  std::atomic<int64_t> capture_cpu_ns_{0};
  mutable std::mutex mutex_;  // guards the histogram and the times
  MicrosecondHistogram skew_;
  int64_t first_pair_ns_ = 0;
  int64_t last_pair_ns_ = 0;
};

// The host's monotonic clock in nanoseconds (the clock of StereoFrame times).
int64_t MonotonicNowNs();
// CPU time the calling thread has used, in nanoseconds.
int64_t ThreadCpuNowNs();

}  // namespace fathom
