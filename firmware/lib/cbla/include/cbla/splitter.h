// Region splitter: finds the cut (dimension of SM, value) that minimises the
// exemplar-weighted variance of S(t+1) in the two halves, each output of
// S(t+1) measured relative to its own variance in the region (as the 2015
// code scaled each output, there by its mean square), so no output's units
// dominate the cut.
//
// Two searches, both over the region's exemplars:
//  - kExactSweep: per dimension, sort the exemplars by that input and sweep
//    every boundary between distinct values with running sums. Sums are exact
//    integers over the mean-centred fixed-point values; each boundary costs
//    two reciprocals and a few multiplies per output, because minimising the
//    within-halves sum of squares is maximising the between-halves one,
//    Σ_o (L_o² / n_L + R_o² / n_R). O(d · n log n).
//  - kRandomCuts: the paper's method, 100 uniformly random cut values per
//    dimension, each scored by a pass over the exemplars. O(d · 100 · n).
// `make bench` compares them (bench_engine: split_* figures).
#pragma once
#include <cstdint>

#include "cbla/exemplar_pool.h"
#include "cbla/prng.h"

namespace cbla {

enum class SplitSearch : uint8_t { kExactSweep = 0, kRandomCuts = 1 };

struct SplitCandidate {
  bool found = false;       // a cut leaving min_side exemplars on each side exists
  uint8_t dim = 0;          // index into SM (0..n_s+n_m-1)
  float value = 0.0f;       // exemplars with SM[dim] < value go left
  float parent_sse = 0.0f;  // Σ squared deviation of S(t+1) in the region, relative per output
                            // (= the number of outputs that vary in the region)
  float split_sse = 0.0f;   // same, summed over the two halves
  uint16_t left_count = 0;
  uint16_t right_count = 0;
  // Relative variance reduction 1 − split_sse / parent_sse (0 when parent_sse = 0).
  float quality() const { return parent_sse > 0.0f ? 1.0f - split_sse / parent_sse : 0.0f; }
};

class Splitter {
 public:
  // `scratch` must hold at least as many entries as the region has exemplars
  // (each packs a sort key and an exemplar index).
  static SplitCandidate find(const ExemplarPool& pool, const ExemplarList& region, uint32_t* scratch,
                             uint16_t scratch_capacity, uint16_t min_side, SplitSearch search, Prng& prng);
};

}  // namespace cbla
