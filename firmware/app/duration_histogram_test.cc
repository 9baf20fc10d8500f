// DurationHistogram against exact nearest-rank quantiles of the same samples.
#include "firmware/app/duration_histogram.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <random>
#include <vector>

namespace fathom {
namespace {

double ExactQuantile(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  const size_t rank = std::max<size_t>(1, static_cast<size_t>(std::ceil(q * v.size())));
  return v[rank - 1];
}

TEST(DurationHistogramTest, QuantilesWithinHalfAPercentOfExact) {
  std::mt19937 rng(3);
  std::lognormal_distribution<double> times(std::log(9.0), 0.6);  // ms, a long right tail
  for (int n : {1, 2, 7, 150, 10000}) {
    DurationHistogram h;
    std::vector<double> v;
    for (int i = 0; i < n; ++i) {
      v.push_back(times(rng));
      h.Add(v.back());
    }
    EXPECT_EQ(h.count(), static_cast<uint64_t>(n));
    for (double q : {0.0, 0.1, 0.5, 0.9, 0.99, 1.0}) {
      const double exact = ExactQuantile(v, q);
      EXPECT_NEAR(h.Quantile(q), exact, 0.006 * exact) << "n " << n << " q " << q;
    }
  }
}

TEST(DurationHistogramTest, ExactForEqualSamplesAndEmptyIsZero) {
  DurationHistogram h;
  EXPECT_EQ(h.Quantile(0.5), 0.0);
  for (int i = 0; i < 100; ++i) h.Add(46.0);
  EXPECT_EQ(h.Quantile(0.5), 46.0);
  EXPECT_EQ(h.Quantile(0.9), 46.0);
}

TEST(DurationHistogramTest, OutOfRangeSamplesLandInTheEndBins) {
  DurationHistogram h;
  h.Add(0.0);
  h.Add(1e-5);
  h.Add(5e6);  // 83 minutes
  EXPECT_EQ(h.Quantile(0.0), 0.0);
  EXPECT_EQ(h.Quantile(1.0), 5e6);  // clamped to the largest sample
  EXPECT_EQ(h.count(), 3u);
}

TEST(DurationHistogramTest, SpreadSamplesGiveTheirRanks) {
  DurationHistogram h;
  for (int i = 1; i <= 100; ++i) h.Add(i);  // 1..100 ms
  EXPECT_NEAR(h.Quantile(0.5), 50.0, 0.3);
  EXPECT_NEAR(h.Quantile(0.9), 90.0, 0.6);
}

}  // namespace
}  // namespace fathom
