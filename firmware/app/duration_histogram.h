// DurationHistogram: bounded-memory quantiles (median, p90) of per-frame stage times.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>

namespace fathom {

// Log-spaced bins, kBinsPerDecade a decade from 1 µs to 100 s (plus one bin each side), so a
// quantile is the geometric middle of its bin: within ±0.6 % of the exact nearest-rank value,
// and exact when every sample is equal (quantiles are clamped to the smallest and largest
// sample; above 100 s, the largest). Fixed size (~6.4 kB) however many samples are added: a
// 10 000-pair replay's timings cost no more memory than a 10-pair one. Not thread-safe.
class DurationHistogram {
 public:
  static constexpr int kBinsPerDecade = 200;
  static constexpr double kMinMs = 1e-3;
  static constexpr int kDecades = 8;  // 1 µs .. 100 s
  static constexpr int kBins = kBinsPerDecade * kDecades + 2;

  void Add(double ms) {
    ++bins_[BinOf(ms)];
    if (count_ == 0 || ms < min_ms_) min_ms_ = ms;
    if (count_ == 0 || ms > max_ms_) max_ms_ = ms;
    ++count_;
  }
  uint64_t count() const { return count_; }

  // The q-quantile (0..1) by nearest rank, the ceil(q·n)-th smallest sample (at least the
  // first): its bin's geometric middle, clamped to the samples' range. 0 when empty.
  double Quantile(double q) const {
    if (count_ == 0) return 0.0;
    q = std::clamp(q, 0.0, 1.0);
    const uint64_t rank =
        std::max<uint64_t>(1, static_cast<uint64_t>(std::ceil(q * static_cast<double>(count_))));
    uint64_t seen = 0;
    for (int bin = 0; bin < kBins; ++bin) {
      seen += bins_[bin];
      if (seen >= rank) return std::clamp(BinMiddle(bin), min_ms_, max_ms_);
    }
    return max_ms_;
  }

 private:
  static int BinOf(double ms) {
    if (!(ms >= kMinMs)) return 0;  // below 1 µs, and NaN
    const int bin = 1 + static_cast<int>(std::log10(ms / kMinMs) * kBinsPerDecade);
    return std::min(bin, kBins - 1);
  }
  static double BinMiddle(int bin) {
    if (bin == 0) return 0.0;
    if (bin == kBins - 1) return HUGE_VAL;  // above 100 s: the largest sample
    return kMinMs * std::pow(10.0, (bin - 0.5) / kBinsPerDecade);
  }

  std::array<uint32_t, kBins> bins_{};
  uint64_t count_ = 0;
  double min_ms_ = 0.0;
  double max_ms_ = 0.0;
};

}  // namespace fathom
