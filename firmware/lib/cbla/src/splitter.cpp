#include "cbla/splitter.h"

#include <cmath>

#include "support/invariant.h"

namespace cbla {

namespace {

constexpr uint32_t kIndexMask = 0xFFFFU;

inline uint16_t index_of(uint32_t packed) { return static_cast<uint16_t>(packed & kIndexMask); }
inline int32_t key_of(uint32_t packed) { return static_cast<int32_t>(packed >> 16U) - 32768; }
inline uint32_t pack(int16_t key, uint16_t index) {
  return (static_cast<uint32_t>(static_cast<int32_t>(key) + 32768) << 16U) | index;
}

// In-place heap sort of packed (key, index) words: no recursion, no
// allocation, O(n log n) worst case, and comparisons are plain integers.
void sift_down(uint32_t* a, uint32_t root, uint32_t end) {
  for (;;) {
    uint32_t child = 2U * root + 1U;
    if (child >= end) return;
    if (child + 1U < end && a[child] < a[child + 1U]) ++child;
    if (a[root] >= a[child]) return;
    const uint32_t t = a[root];
    a[root] = a[child];
    a[child] = t;
    root = child;
  }
}

void heap_sort(uint32_t* a, uint32_t n) {
  if (n < 2U) return;
  for (uint32_t start = n / 2U; start-- > 0U;) sift_down(a, start, n);
  for (uint32_t end = n - 1U; end > 0U; --end) {
    const uint32_t t = a[0];
    a[0] = a[end];
    a[end] = t;
    sift_down(a, 0, end);
  }
}

// Between-halves sum of squares of the centred outputs, each output weighed.
inline float between(const int32_t* left, const int32_t* total, const float* unit2, uint8_t n_s, uint32_t n_left,
                     uint32_t n) {
  const float inv_l = 1.0f / static_cast<float>(n_left);
  const float inv_r = 1.0f / static_cast<float>(n - n_left);
  float g = 0.0f;
  for (uint8_t o = 0; o < n_s; ++o) {
    const float l = static_cast<float>(left[o]);
    const float r = static_cast<float>(total[o] - left[o]);
    g += unit2[o] * (l * l * inv_l + r * r * inv_r);
  }
  return g;
}

// The paper's method: 100 uniformly random cut values per dimension, each
// scored in float by a pass over the exemplars.
SplitCandidate random_cuts(const ExemplarPool& pool, const ExemplarList& region, uint32_t* scratch,
                           uint16_t scratch_capacity, uint16_t min_side, Prng& prng) {
  SplitCandidate best;
  const uint8_t n_s = pool.n_s();
  const uint8_t n_in = static_cast<uint8_t>(pool.n_s() + pool.n_m());
  const uint8_t base = n_in;  // S(t+1) block
  uint16_t n = 0;
  for (uint16_t idx = region.head; idx != kNoExemplar && n < scratch_capacity; idx = pool.next(idx)) scratch[n++] = idx;
  if (min_side < 1U) min_side = 1U;
  if (n < 2U * min_side) return best;
  CBLA_INVARIANT(n >= 2U);  // min_side >= 1: every division by n below is safe

  // Centre the outputs on their integer mean so every running sum fits int32
  // (|deviation| < 2^16, n < 2^12) and float round-off stays relative to the
  // spread, not to the absolute level.
  float unit2[kMaxSensors] = {};  // weight of each output's squared deviations (fixed-point units)
  int32_t mean[kMaxSensors] = {};
  int32_t total[kMaxSensors] = {};
  float parent = 0.0f;
  for (uint8_t o = 0; o < n_s; ++o) {
    const uint8_t v = static_cast<uint8_t>(base + o);
    int64_t sum = 0;
    for (uint16_t i = 0; i < n; ++i) sum += pool.raw_unchecked(index_of(scratch[i]), v);
    mean[o] = static_cast<int32_t>(sum / static_cast<int64_t>(n));
    int64_t sq = 0;
    int32_t tot = 0;
    for (uint16_t i = 0; i < n; ++i) {
      const int32_t d = pool.raw_unchecked(index_of(scratch[i]), v) - mean[o];
      tot += d;
      sq += static_cast<int64_t>(d) * d;
    }
    total[o] = tot;
    // Exact n·Σd² − (Σd)², then one division: the output's sum of squares
    // in fixed-point units².
    const int64_t num = static_cast<int64_t>(n) * sq - static_cast<int64_t>(tot) * tot;
    const float sse = static_cast<float>(num) / static_cast<float>(n);
    // Each output is measured in units of its own range (the node spec's),
    // so outputs in different units are commensurate (IR counts beside
    // accelerometer counts) while an output that barely varies here, such
    // as the IR of an empty room, weighs as little as its variance is
    // small: its noise cannot decide the cut. (Weighing by the region's own
    // spread made that noise count as much as the main output.) An output
    // that is constant here (variance under a quarter of its resolution
    // step²) has nothing to explain and is left out.
    const float range_units = (pool.hi(v) - pool.lo(v)) / pool.resolution(v);
    if (sse > 0.25f * static_cast<float>(n) && range_units > 0.0f) {
      unit2[o] = 1.0f / (range_units * range_units);
      parent += unit2[o] * sse;
    } else {
      unit2[o] = 0.0f;
    }
  }
  best.parent_sse = parent;
  float best_g = -1.0f;

  for (uint8_t d = 0; d < n_in; ++d) {
    float lo = pool.value(index_of(scratch[0]), d);
    float hi = lo;
    for (uint16_t i = 1; i < n; ++i) {
      const float v = pool.value(index_of(scratch[i]), d);
      if (v < lo) lo = v;
      if (v > hi) hi = v;
    }
    if (!(hi > lo)) continue;
    for (uint8_t trial = 0; trial < 100U; ++trial) {
      const float cut = prng.uniform(lo, hi);
      int32_t left[kMaxSensors] = {};
      uint32_t n_left = 0;
      for (uint16_t i = 0; i < n; ++i) {
        const uint16_t idx = index_of(scratch[i]);
        if (pool.value(idx, d) < cut) {
          for (uint8_t o = 0; o < n_s; ++o)
            left[o] += pool.raw_unchecked(idx, static_cast<uint8_t>(base + o)) - mean[o];
          ++n_left;
        }
      }
      if (n_left < min_side || n - n_left < min_side) continue;
      const float g = between(left, total, unit2, n_s, n_left, n);
      if (g > best_g) {
        best_g = g;
        best.found = true;
        best.dim = d;
        best.value = cut;
        best.left_count = static_cast<uint16_t>(n_left);
        best.right_count = static_cast<uint16_t>(n - n_left);
      }
    }
  }
  if (best.found) {
    // Within-halves SSE = total SSE − (between-halves SS − what the global
    // mean offset contributes, Σ_o (Σd)²/n).
    float offset = 0.0f;
    for (uint8_t o = 0; o < n_s; ++o) {
      const float t = static_cast<float>(total[o]);
      offset += unit2[o] * t * t / static_cast<float>(n);
    }
    const float explained = best_g - offset;
    const float within = parent - explained;
    best.split_sse = within > 0.0f ? within : 0.0f;
  } else {
    best.split_sse = parent;
  }
  return best;
}

// Work units (≈ Cortex-M4 instructions, soft float) of the sweep's pieces,
// so a budget means about the same time whatever the region.
constexpr uint32_t kCostPerMomentVisit = 60;   // per exemplar and output, three passes
constexpr uint32_t kCostPerSortedEntry = 110;  // pack + heap sort, per entry (n log n at n ≈ 400)
constexpr uint32_t kCostPerBoundary = 45;      // plus kCostPerBoundaryOutput per output
constexpr uint32_t kCostPerBoundaryOutput = 20;
constexpr uint32_t kCostPerQualityVisit = 40;  // the chosen cut's exact sums

inline uint32_t charge(uint32_t* budget, uint32_t cost) {
  *budget = *budget > cost ? *budget - cost : 0U;
  return *budget;
}

// Bits needed for v (0 for 0).
inline uint8_t bit_length(uint64_t v) {
  uint8_t bits = 0;
  while (v != 0U) {
    v >>= 1U;
    ++bits;
  }
  return bits;
}

}  // namespace

void ExactSweep::start(const ExemplarPool& pool, const ExemplarList& region, uint32_t* scratch,
                       uint16_t scratch_capacity, uint16_t min_side) {
  best_ = SplitCandidate{};
  have_best_ = false;
  best_score_ = 0;
  n_s_ = pool.n_s();
  n_in_ = static_cast<uint8_t>(pool.n_s() + pool.n_m());
  min_side_ = min_side < 1U ? 1U : min_side;
  n_ = 0;
  for (uint16_t idx = region.head; idx != kNoExemplar && n_ < scratch_capacity; idx = pool.next(idx))
    scratch[n_++] = idx;
  dim_ = 0;
  i_ = 0;
  max_square_sum_ = 0;
  phase_ = n_ < 2U * min_side_ ? Phase::kDone : Phase::kMoments;
  if (phase_ == Phase::kDone) best_.split_sse = best_.parent_sse;
}

void ExactSweep::moments(const ExemplarPool& pool, const uint32_t* scratch, uint8_t o) {
  CBLA_INVARIANT(n_ >= 2U && o < n_s_);  // min_side >= 1: every division by n below is safe
  const uint16_t n = n_;
  const uint8_t v = static_cast<uint8_t>(n_in_ + o);
  // Exact n·Σx² − (Σx)² in one pass (|x| < 2^15, n < 2^13: Σx² < 2^43), then
  // one division: the output's sum of squares in fixed-point units².
  int64_t sum = 0;
  int64_t sq = 0;
  for (uint16_t i = 0; i < n; ++i) {
    const int32_t x = pool.row_unchecked(index_of(scratch[i]))[v];
    sum += x;
    sq += static_cast<int64_t>(x) * x;
  }
  // Centre the output on its integer mean so every running sum fits int32
  // (|deviation| < 2^16, n < 2^12) and float round-off stays relative to the
  // spread, not to the absolute level.
  mean_[o] = static_cast<int32_t>(sum / static_cast<int64_t>(n));
  const int64_t num = static_cast<int64_t>(n) * sq - sum * sum;
  const float sse = static_cast<float>(num) / static_cast<float>(n);
  // Each output is measured in units of its own range (the node spec's),
  // so outputs in different units are commensurate (IR counts beside
  // accelerometer counts) while one that barely varies here, such as the IR
  // of an empty room, weighs as little as its variance is small: its noise
  // cannot decide the cut (docs/engine.md). An output that is constant here
  // (variance under a quarter of its resolution step²) has nothing to
  // explain and is left out.
  multiplier_[o] = 0;
  unit2_[o] = 0.0f;
  const float range_units = (pool.hi(v) - pool.lo(v)) / pool.resolution(v);
  if (sse > 0.25f * static_cast<float>(n) && range_units >= 1.0f) {
    unit2_[o] = 1.0f / (range_units * range_units);
    best_.parent_sse += unit2_[o] * sse;
    // Deviations in units of range / 2^15: the pool scales every variable's
    // range to between 2^14 and 2^15 fixed-point units, so the multiplier
    // stays within 2^17 and the scaled deviations keep the fixed-point
    // resolution.
    multiplier_[o] = static_cast<int32_t>(static_cast<float>(1UL << 31) / range_units);
  }
  int32_t total = 0;
  uint64_t magnitude = 0;
  for (uint16_t i = 0; i < n; ++i) {
    const int32_t u = scaled(pool.row_unchecked(index_of(scratch[i])), o);
    total += u;
    magnitude += static_cast<uint64_t>(u < 0 ? -static_cast<int64_t>(u) : u);
  }
  total_[o] = total;
  // |Σ_left u| ≤ Σ|u|: a bound on every square the sweep forms. Sums of
  // squares are shifted to 31 bits before the reciprocals multiply them, so
  // no product overflows 64 bits.
  max_square_sum_ += magnitude * magnitude;
  const uint8_t bits = bit_length(max_square_sum_);
  shift_ = bits > 31U ? static_cast<uint8_t>(bits - 31U) : 0U;
}

void ExactSweep::quality(const ExemplarPool& pool, const uint32_t* scratch) {
  if (!have_best_) {
    best_.split_sse = best_.parent_sse;
    return;
  }
  // The chosen cut scored exactly, as the float search scored every cut:
  // between-halves sum of squares from integer sums of the deviations.
  int32_t left[kMaxSensors] = {};
  int32_t total[kMaxSensors] = {};
  uint32_t n_left = 0;
  for (uint16_t i = 0; i < n_; ++i) {
    const uint16_t idx = index_of(scratch[i]);
    const bool is_left = pool.raw_unchecked(idx, best_.dim) <= best_key_;
    for (uint8_t o = 0; o < n_s_; ++o) {
      const int32_t d = pool.raw_unchecked(idx, static_cast<uint8_t>(n_in_ + o)) - mean_[o];
      total[o] += d;
      if (is_left) left[o] += d;
    }
    if (is_left) ++n_left;
  }
  CBLA_INVARIANT(n_left == best_.left_count);
  const float g = between(left, total, unit2_, n_s_, n_left, n_);
  // Within-halves SSE = total SSE − (between-halves SS − what the global
  // mean offset contributes, Σ_o (Σd)²/n).
  float offset = 0.0f;
  for (uint8_t o = 0; o < n_s_; ++o) {
    const float t = static_cast<float>(total[o]);
    offset += unit2_[o] * t * t / static_cast<float>(n_);
  }
  const float within = best_.parent_sse - (g - offset);
  best_.split_sse = within > 0.0f ? within : 0.0f;
}

bool ExactSweep::run(const ExemplarPool& pool, uint32_t* scratch, uint32_t* budget) {
  const uint32_t boundary_cost = kCostPerBoundary + kCostPerBoundaryOutput * n_s_;
  while (phase_ != Phase::kDone) {
    if (*budget == 0U) return false;
    switch (phase_) {
      case Phase::kMoments:  // one output at a time
        moments(pool, scratch, i_);
        charge(budget, kCostPerMomentVisit * n_);
        if (++i_ >= n_s_) phase_ = Phase::kSort;
        break;
      case Phase::kSort:
        for (uint16_t i = 0; i < n_; ++i) {
          const uint16_t idx = index_of(scratch[i]);
          scratch[i] = pack(pool.raw_unchecked(idx, dim_), idx);
        }
        heap_sort(scratch, n_);
        for (uint8_t o = 0; o < n_s_; ++o) left_[o] = 0;
        i_ = 0;
        charge(budget, kCostPerSortedEntry * n_);
        phase_ = Phase::kSweep;
        break;
      case Phase::kSweep: {
        const uint32_t n = n_;
        while (i_ + 1U < n && *budget > 0U) {
          const uint16_t i = i_++;
          charge(budget, boundary_cost);
          const uint16_t idx = index_of(scratch[i]);
          const int16_t* row = pool.row_unchecked(idx);
          for (uint8_t o = 0; o < n_s_; ++o) left_[o] += scaled(row, o);
          const uint32_t n_left = i + 1U;
          if (key_of(scratch[i]) == key_of(scratch[i + 1U])) continue;  // cut only between distinct values
          if (n_left < min_side_ || n - n_left < min_side_) continue;
          // Σ_o L_o² and Σ_o R_o² of the scaled deviations, exactly.
          uint64_t left_sq = 0;
          uint64_t right_sq = 0;
          for (uint8_t o = 0; o < n_s_; ++o) {
            const int64_t l = left_[o];
            const int64_t r = static_cast<int64_t>(total_[o]) - left_[o];
            left_sq += static_cast<uint64_t>(l * l);
            right_sq += static_cast<uint64_t>(r * r);
          }
          // L²/n_L + R²/n_R with 31-bit reciprocals: products stay below 2^62.
          const uint64_t score =
              (left_sq >> shift_) * (0x7FFFFFFFU / n_left) + (right_sq >> shift_) * (0x7FFFFFFFU / (n - n_left));
          if (!have_best_ || score > best_score_) {
            have_best_ = true;
            best_score_ = score;
            best_.found = true;
            best_.dim = dim_;
            best_key_ = static_cast<int16_t>(key_of(scratch[i]));
            // Midpoint in real units; both neighbours are exact fixed-point values.
            best_.value = 0.5f * (pool.value(idx, dim_) + pool.value(index_of(scratch[i + 1U]), dim_));
            best_.left_count = static_cast<uint16_t>(n_left);
            best_.right_count = static_cast<uint16_t>(n - n_left);
          }
        }
        if (i_ + 1U >= n) {
          ++dim_;
          phase_ = dim_ < n_in_ ? Phase::kSort : Phase::kQuality;
        }
        break;
      }
      case Phase::kQuality:
        quality(pool, scratch);
        charge(budget, kCostPerQualityVisit * n_ * n_s_);
        phase_ = Phase::kDone;
        break;
      case Phase::kDone: break;
    }
  }
  return true;
}

SplitCandidate Splitter::find(const ExemplarPool& pool, const ExemplarList& region, uint32_t* scratch,
                              uint16_t scratch_capacity, uint16_t min_side, SplitSearch search, Prng& prng) {
  if (search == SplitSearch::kExactSweep) {
    ExactSweep sweep;
    sweep.start(pool, region, scratch, scratch_capacity, min_side);
    uint32_t unlimited = 0xFFFFFFFFU;
    while (!sweep.run(pool, scratch, &unlimited)) unlimited = 0xFFFFFFFFU;
    return sweep.result();
  }
  return random_cuts(pool, region, scratch, scratch_capacity, min_side, prng);
}

}  // namespace cbla
