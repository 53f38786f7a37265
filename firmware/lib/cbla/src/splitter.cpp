#include "cbla/splitter.h"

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

}  // namespace

SplitCandidate Splitter::find(const ExemplarPool& pool, const ExemplarList& region, uint32_t* scratch,
                              uint16_t scratch_capacity, uint16_t min_side, SplitSearch search, Prng& prng) {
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
    if (search == SplitSearch::kExactSweep) {
      for (uint16_t i = 0; i < n; ++i) {
        const uint16_t idx = index_of(scratch[i]);
        scratch[i] = pack(pool.raw_unchecked(idx, d), idx);
      }
      heap_sort(scratch, n);
      int32_t left[kMaxSensors] = {};
      for (uint16_t i = 0; i + 1U < n; ++i) {
        const uint16_t idx = index_of(scratch[i]);
        for (uint8_t o = 0; o < n_s; ++o) left[o] += pool.raw_unchecked(idx, static_cast<uint8_t>(base + o)) - mean[o];
        const uint32_t n_left = i + 1U;
        if (key_of(scratch[i]) == key_of(scratch[i + 1U])) continue;  // cut only between distinct values
        if (n_left < min_side || n - n_left < min_side) continue;
        const float g = between(left, total, unit2, n_s, n_left, n);
        if (g > best_g) {
          best_g = g;
          best.found = true;
          best.dim = d;
          // Midpoint in real units; both neighbours are exact fixed-point values.
          best.value = 0.5f * (pool.value(idx, d) + pool.value(index_of(scratch[i + 1U]), d));
          best.left_count = static_cast<uint16_t>(n_left);
          best.right_count = static_cast<uint16_t>(n - n_left);
        }
      }
    } else {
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

}  // namespace cbla
