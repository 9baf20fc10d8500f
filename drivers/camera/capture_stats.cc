// CaptureStats: counters and the skew histogram shared by the capture backends.
#include "drivers/camera/capture_stats.h"

#include <algorithm>
#include <cmath>
#include <ctime>

namespace fathom {

int MicrosecondHistogram::BinOf(double us) {
  if (!(us > 0.0)) return 0;
  if (us < kFineBins) return static_cast<int>(us);
  const int coarse = static_cast<int>((us - kFineBins) / 50.0);
  return coarse < kCoarseBins ? kFineBins + coarse : kBins - 1;
}

double MicrosecondHistogram::BinMid(int bin) {
  if (bin < kFineBins) return bin + 0.5;
  if (bin < kFineBins + kCoarseBins) return kFineBins + (bin - kFineBins) * 50.0 + 25.0;
  return kFineBins + kCoarseBins * 50.0;
}

void MicrosecondHistogram::Add(double us) {
  ++bins_[BinOf(us)];
  ++count_;
  max_us_ = std::max(max_us_, us);
}

void MicrosecondHistogram::Clear() {
  bins_.fill(0);
  count_ = 0;
  max_us_ = 0.0;
}

double MicrosecondHistogram::Quantile(double q) const {
  if (count_ == 0) return 0.0;
  q = std::clamp(q, 0.0, 1.0);
  // The smallest bin whose cumulative count reaches ceil(q·n) (at least the first sample).
  const uint64_t rank = std::max<uint64_t>(1, static_cast<uint64_t>(std::ceil(q * count_)));
  uint64_t seen = 0;
  for (int bin = 0; bin < kBins; ++bin) {
    seen += bins_[bin];
    if (seen >= rank) return std::min(BinMid(bin), max_us_);
  }
  return max_us_;
}

void CaptureStats::Reset() {
  for (auto* c : {&triggers_, &pairs_, &dropped_, &incomplete_, &missing_, &queue_full_, &timeouts_,
                  &disconnects_, &reconnects_, &resyncs_}) {
    c->store(0, std::memory_order_relaxed);
  }
  capture_cpu_ns_.store(0, std::memory_order_relaxed);
  std::lock_guard<std::mutex> lock(mutex_);
  skew_.Clear();
  first_pair_ns_ = 0;
  last_pair_ns_ = 0;
}

void CaptureStats::AddTrigger(double skew_us) {
  triggers_.fetch_add(1, std::memory_order_relaxed);
  std::lock_guard<std::mutex> lock(mutex_);
  skew_.Add(skew_us);
}

void CaptureStats::AddPair(int64_t now_ns) {
  pairs_.fetch_add(1, std::memory_order_relaxed);
  std::lock_guard<std::mutex> lock(mutex_);
  if (first_pair_ns_ == 0) first_pair_ns_ = now_ns;
  last_pair_ns_ = now_ns;
}

CaptureCounters CaptureStats::Snapshot() const {
  CaptureCounters c;
  c.triggers = triggers_.load(std::memory_order_relaxed);
  c.pairs = pairs_.load(std::memory_order_relaxed);
  c.dropped = dropped_.load(std::memory_order_relaxed);
  c.incomplete = incomplete_.load(std::memory_order_relaxed);
  c.missing = missing_.load(std::memory_order_relaxed);
  c.queue_full = queue_full_.load(std::memory_order_relaxed);
  c.timeouts = timeouts_.load(std::memory_order_relaxed);
  c.disconnects = disconnects_.load(std::memory_order_relaxed);
  c.reconnects = reconnects_.load(std::memory_order_relaxed);
  c.resyncs = resyncs_.load(std::memory_order_relaxed);
  c.capture_cpu_s = capture_cpu_ns_.load(std::memory_order_relaxed) * 1e-9;
  std::lock_guard<std::mutex> lock(mutex_);
  c.skew_p50_us = skew_.Quantile(0.50);
  c.skew_p99_us = skew_.Quantile(0.99);
  c.skew_max_us = skew_.max_us();
  c.elapsed_s = (last_pair_ns_ - first_pair_ns_) * 1e-9;
  // Rate over the intervals between delivered pairs (the first pair opens the clock).
  c.pairs_per_s = (c.elapsed_s > 0.0 && c.pairs > 1) ? (c.pairs - 1) / c.elapsed_s : 0.0;
  return c;
}

int64_t MonotonicNowNs() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1000000000 + ts.tv_nsec;
}

int64_t ThreadCpuNowNs() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1000000000 + ts.tv_nsec;
}

}  // namespace fathom
