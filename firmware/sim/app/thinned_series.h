// A time series for run statistics that keeps at most `capacity` buckets, so
// a week-long simulation does not hold every step in memory. Until the
// capacity is reached each bucket is one sample and every figure is exact;
// then neighbouring buckets are merged pairwise (each bucket becomes the mean
// of twice as many samples) and range means are weighted by the overlap of a
// bucket with the range, so the first or last fifth of a long series is its
// mean to within one bucket.
#pragma once
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <vector>

namespace cbla::sim {

class ThinnedSeries {
 public:
  static constexpr size_t kDefaultCapacity = 8192;

  explicit ThinnedSeries(size_t capacity = kDefaultCapacity) : capacity_(capacity < 2 ? 2 : capacity & ~size_t{1}) {}

  void push(float v) {
    last_ = v;
    max_ = std::max(max_, v);
    ++count_;
    pending_sum_ += static_cast<double>(v);
    if (++pending_n_ < stride_) return;
    buckets_.push_back(static_cast<float>(pending_sum_ / static_cast<double>(stride_)));
    pending_sum_ = 0.0;
    pending_n_ = 0;
    if (buckets_.size() == capacity_) merge_pairs();
  }

  uint64_t size() const { return count_; }
  float last() const { return last_; }
  float max() const { return count_ ? max_ : 0.0f; }  // 0 when empty, as the summary reports it

  // Mean of the samples with index in [from, to); 0 for an empty range.
  double mean(uint64_t from, uint64_t to) const {
    to = std::min(to, count_);
    if (to <= from) return 0.0;
    double sum = 0.0;
    for (size_t j = 0; j < buckets_.size(); ++j) {
      sum += static_cast<double>(buckets_[j]) * static_cast<double>(overlap(from, to, j * stride_, (j + 1) * stride_));
    }
    const uint64_t tail_from = static_cast<uint64_t>(buckets_.size()) * stride_;
    sum += pending_sum_ * static_cast<double>(overlap(from, to, tail_from, count_)) /
           static_cast<double>(pending_n_ ? pending_n_ : 1);
    return sum / static_cast<double>(to - from);
  }

  uint64_t samples_per_bucket() const { return stride_; }

 private:
  static uint64_t overlap(uint64_t a0, uint64_t a1, uint64_t b0, uint64_t b1) {
    const uint64_t lo = std::max(a0, b0), hi = std::min(a1, b1);
    return hi > lo ? hi - lo : 0;
  }

  void merge_pairs() {
    for (size_t j = 0; j < buckets_.size() / 2; ++j) buckets_[j] = 0.5f * (buckets_[2 * j] + buckets_[2 * j + 1]);
    buckets_.resize(buckets_.size() / 2);
    stride_ *= 2;
  }

  size_t capacity_;
  std::vector<float> buckets_;
  uint64_t stride_ = 1;  // samples per full bucket
  double pending_sum_ = 0.0;
  uint64_t pending_n_ = 0;  // samples in the bucket being filled
  uint64_t count_ = 0;
  float last_ = 0.0f;
  float max_ = -std::numeric_limits<float>::infinity();
};

}  // namespace cbla::sim
