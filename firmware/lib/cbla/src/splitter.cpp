#include "cbla/splitter.h"

namespace cbla {

namespace {

// Exact running sums of the S(t+1) block in fixed point.
struct Sums {
  int64_t sum[kMaxSensors] = {};
  int64_t sq[kMaxSensors] = {};
  uint32_t n = 0;

  void add(const ExemplarPool& pool, uint16_t idx, uint8_t base, uint8_t n_s) {
    for (uint8_t o = 0; o < n_s; ++o) {
      const int64_t v = pool.raw(idx, static_cast<uint8_t>(base + o));
      sum[o] += v;
      sq[o] += v * v;
    }
    ++n;
  }
  // Σ (y − mean)² in real units², from the exact n·Σy² − (Σy)².
  float sse(const float* unit2, uint8_t n_s) const {
    if (n == 0U) return 0.0f;
    float total = 0.0f;
    for (uint8_t o = 0; o < n_s; ++o) {
      const int64_t num = static_cast<int64_t>(n) * sq[o] - sum[o] * sum[o];
      total += static_cast<float>(num) / static_cast<float>(n) * unit2[o];
    }
    return total;
  }
  Sums minus(const Sums& other, uint8_t n_s) const {
    Sums r;
    for (uint8_t o = 0; o < n_s; ++o) {
      r.sum[o] = sum[o] - other.sum[o];
      r.sq[o] = sq[o] - other.sq[o];
    }
    r.n = n - other.n;
    return r;
  }
};

// In-place heap sort of indices by one stored variable: no recursion, no
// allocation, O(n log n) worst case.
void sift_down(const ExemplarPool& pool, uint8_t var, uint16_t* a, uint16_t start, uint16_t end) {
  uint32_t root = start;
  for (;;) {
    uint32_t child = 2U * root + 1U;
    if (child >= end) return;
    if (child + 1U < end && pool.raw(a[child], var) < pool.raw(a[child + 1U], var)) ++child;
    if (pool.raw(a[root], var) >= pool.raw(a[child], var)) return;
    const uint16_t t = a[root];
    a[root] = a[child];
    a[child] = t;
    root = child;
  }
}

void sort_by(const ExemplarPool& pool, uint8_t var, uint16_t* a, uint16_t n) {
  if (n < 2U) return;
  for (int32_t start = n / 2 - 1; start >= 0; --start) sift_down(pool, var, a, static_cast<uint16_t>(start), n);
  for (uint16_t end = static_cast<uint16_t>(n - 1U); end > 0U; --end) {
    const uint16_t t = a[0];
    a[0] = a[end];
    a[end] = t;
    sift_down(pool, var, a, 0, end);
  }
}

}  // namespace

SplitCandidate Splitter::find(const ExemplarPool& pool, const ExemplarList& region, uint16_t* scratch,
                              uint16_t scratch_capacity, uint16_t min_side, SplitSearch search, Prng& prng) {
  SplitCandidate best;
  const uint8_t n_s = pool.n_s();
  const uint8_t n_in = static_cast<uint8_t>(pool.n_s() + pool.n_m());
  const uint8_t base = n_in;  // S(t+1) block
  uint16_t n = 0;
  for (uint16_t idx = region.head; idx != kNoExemplar && n < scratch_capacity; idx = pool.next(idx)) scratch[n++] = idx;
  if (min_side < 1U) min_side = 1U;
  if (n < 2U * min_side) return best;

  float unit2[kMaxSensors] = {};
  for (uint8_t o = 0; o < n_s; ++o) {
    const float r = pool.resolution(static_cast<uint8_t>(base + o));
    unit2[o] = r * r;
  }
  Sums total;
  for (uint16_t i = 0; i < n; ++i) total.add(pool, scratch[i], base, n_s);
  const float parent = total.sse(unit2, n_s);
  best.parent_sse = parent;
  float best_sse = parent;

  for (uint8_t d = 0; d < n_in; ++d) {
    if (search == SplitSearch::kExactSweep) {
      sort_by(pool, d, scratch, n);
      Sums left;
      for (uint16_t i = 0; i + 1U < n; ++i) {
        left.add(pool, scratch[i], base, n_s);
        const uint16_t n_left = static_cast<uint16_t>(i + 1U);
        const int16_t here = pool.raw(scratch[i], d);
        const int16_t after = pool.raw(scratch[i + 1U], d);
        if (here == after) continue;  // a cut must fall between distinct values
        if (n_left < min_side || n - n_left < min_side) continue;
        const float sse = left.sse(unit2, n_s) + total.minus(left, n_s).sse(unit2, n_s);
        if (!best.found || sse < best_sse) {
          best.found = true;
          best_sse = sse;
          best.dim = d;
          // Midpoint in real units; both neighbours are exact fixed-point values.
          best.value = 0.5f * (pool.value(scratch[i], d) + pool.value(scratch[i + 1U], d));
          best.left_count = n_left;
          best.right_count = static_cast<uint16_t>(n - n_left);
        }
      }
    } else {
      float lo = pool.value(scratch[0], d);
      float hi = lo;
      for (uint16_t i = 1; i < n; ++i) {
        const float v = pool.value(scratch[i], d);
        if (v < lo) lo = v;
        if (v > hi) hi = v;
      }
      if (!(hi > lo)) continue;
      for (uint8_t trial = 0; trial < 100U; ++trial) {
        const float cut = prng.uniform(lo, hi);
        Sums left;
        for (uint16_t i = 0; i < n; ++i) {
          if (pool.value(scratch[i], d) < cut) left.add(pool, scratch[i], base, n_s);
        }
        const uint32_t n_left = left.n;
        if (n_left < min_side || n - n_left < min_side) continue;
        const float sse = left.sse(unit2, n_s) + total.minus(left, n_s).sse(unit2, n_s);
        if (!best.found || sse < best_sse) {
          best.found = true;
          best_sse = sse;
          best.dim = d;
          best.value = cut;
          best.left_count = static_cast<uint16_t>(n_left);
          best.right_count = static_cast<uint16_t>(n - n_left);
        }
      }
    }
  }
  best.split_sse = best_sse;
  return best;
}

}  // namespace cbla
