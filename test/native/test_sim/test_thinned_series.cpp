// ThinnedSeries: exact below its capacity, bounded and close above it.
#include <gtest/gtest.h>

#include <vector>

#include "cbla/prng.h"
#include "thinned_series.h"

using cbla::sim::ThinnedSeries;

namespace {
double brute_mean(const std::vector<float>& v, size_t a, size_t b) {
  double s = 0.0;
  for (size_t i = a; i < b; ++i) s += static_cast<double>(v[i]);
  return b > a ? s / static_cast<double>(b - a) : 0.0;
}
}  // namespace

TEST(ThinnedSeries, ExactBelowCapacity) {
  ThinnedSeries series(64);
  std::vector<float> all;
  cbla::Prng prng(5);
  for (int i = 0; i < 63; ++i) {
    const float v = prng.uniform(-50.0f, 50.0f);
    series.push(v);
    all.push_back(v);
  }
  EXPECT_EQ(series.size(), 63U);
  EXPECT_EQ(series.samples_per_bucket(), 1U);
  for (size_t a : {0U, 5U, 12U, 62U}) {
    for (size_t b : {a, a + 1, size_t{40}, size_t{63}}) {
      if (b < a) continue;
      EXPECT_NEAR(series.mean(a, b), brute_mean(all, a, b), 1e-5) << a << ".." << b;
    }
  }
  EXPECT_EQ(series.last(), all.back());
  EXPECT_EQ(series.mean(10, 5), 0.0) << "empty range";
  EXPECT_EQ(series.mean(60, 1000), brute_mean(all, 60, 63)) << "clipped to the samples held";
}

TEST(ThinnedSeries, BoundedAndCloseAboveCapacity) {
  ThinnedSeries series(16);
  std::vector<float> all;
  for (int i = 0; i < 1000; ++i) {
    const float v = static_cast<float>(i % 100 == 0 ? 5000 : i);  // a ramp with a few spikes
    series.push(v);
    all.push_back(v);
  }
  EXPECT_EQ(series.size(), 1000U);
  EXPECT_GE(series.samples_per_bucket(), 1000U / 16U) << "at most 16 buckets kept";
  EXPECT_EQ(series.max(), 5000.0f) << "the maximum is exact";
  EXPECT_EQ(series.last(), 999.0f);
  // Within one bucket's worth of the ramp (64 samples) of the true means.
  EXPECT_NEAR(series.mean(0, 1000), brute_mean(all, 0, 1000), 1e-3) << "the whole series is exact";
  EXPECT_NEAR(series.mean(0, 200), brute_mean(all, 0, 200), 64.0);
  EXPECT_NEAR(series.mean(800, 1000), brute_mean(all, 800, 1000), 64.0);
  EXPECT_LT(series.mean(0, 200), series.mean(800, 1000)) << "the ramp still rises";
}

TEST(ThinnedSeries, EmptySeriesReportsZeros) {
  ThinnedSeries series;
  EXPECT_EQ(series.size(), 0U);
  EXPECT_EQ(series.mean(0, 10), 0.0);
  EXPECT_EQ(series.max(), 0.0f);
  EXPECT_EQ(series.last(), 0.0f);
}
