// Region splitter: finds the cut (dimension of SM, value) that minimises the
// exemplar-weighted variance of S(t+1) in the two halves, each output of
// S(t+1) measured in units of its own range (the node spec's; the 2015 code
// scaled each output by its mean square, also a fixed scale), so no output's
// units dominate the cut and an output that barely varies cannot decide it.
//
// Two searches, both over the region's exemplars:
//  - kExactSweep: per dimension, sort the exemplars by that input and sweep
//    every boundary between distinct values with running sums. Minimising the
//    within-halves sum of squares is maximising the between-halves one,
//    Σ_o (L_o² / n_L + R_o² / n_R), with each output's deviations divided by
//    its spread. The sweep scores a boundary in integers only (the board has
//    no FPU): deviations scaled to 1/256 of their output's standard
//    deviation, 64-bit sums of squares, the two divisions as 32-bit
//    reciprocals; the chosen cut's quality is then computed exactly, in
//    float, from integer sums. O(d · n log n). It runs as a resumable job
//    (ExactSweep): a caller with a time budget runs it in slices.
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

// The exact sweep as a job that can stop and resume: all its state is in
// this fixed-size object and the caller's scratch (which it owns until
// done). Deterministic: the same exemplars give the same cut however the
// work is sliced. The exemplars of the region must not change while it runs.
class ExactSweep {
 public:
  // Collects the region's exemplars into `scratch`; no other work.
  void start(const ExemplarPool& pool, const ExemplarList& region, uint32_t* scratch, uint16_t scratch_capacity,
             uint16_t min_side);
  // Works until done or about `*budget` units are spent (≈ Cortex-M4
  // instructions; one atomic piece, such as a sort, may overrun it);
  // subtracts what it spent. Returns true when the search is done.
  bool run(const ExemplarPool& pool, uint32_t* scratch, uint32_t* budget);
  bool done() const { return phase_ == Phase::kDone; }
  const SplitCandidate& result() const { return best_; }

 private:
  enum class Phase : uint8_t { kMoments = 0, kSort = 1, kSweep = 2, kQuality = 3, kDone = 4 };
  // Mean, spread and scaled total of output o.
  void moments(const ExemplarPool& pool, const uint32_t* scratch, uint8_t o);
  // Output o's deviation from its mean in 1/2^15 of its range, from an exemplar's row.
  int32_t scaled(const int16_t* row, uint8_t o) const {
    const int32_t d = row[n_in_ + o] - mean_[o];
    return static_cast<int32_t>((static_cast<int64_t>(d) * multiplier_[o]) / 65536);
  }
  void quality(const ExemplarPool& pool, const uint32_t* scratch);

  Phase phase_ = Phase::kDone;
  SplitCandidate best_;
  uint16_t n_ = 0;
  uint16_t min_side_ = 1;
  uint16_t i_ = 0;  // next output of the moments, next boundary of the sweep
  uint8_t dim_ = 0;
  uint8_t n_s_ = 0;
  uint8_t n_in_ = 0;
  uint8_t shift_ = 0;  // of the sums of squares before the reciprocals
  bool have_best_ = false;
  int16_t best_key_ = 0;  // the cut's left side is SM[dim] <= best_key_ (raw)
  uint64_t best_score_ = 0;
  uint64_t max_square_sum_ = 0;  // Σ_o (Σ|u|)², bounds every sum of squares
  int32_t mean_[kMaxSensors] = {};
  int32_t multiplier_[kMaxSensors] = {};  // 2^31 / range_o (fixed-point units), 0 for a constant output
  int32_t total_[kMaxSensors] = {};       // Σ of the scaled deviations
  int32_t left_[kMaxSensors] = {};        // running Σ left of the boundary
  float unit2_[kMaxSensors] = {};         // 1 / range_o² (fixed-point units²), 0 if constant
};

class Splitter {
 public:
  // `scratch` must hold at least as many entries as the region has exemplars
  // (each packs a sort key and an exemplar index).
  static SplitCandidate find(const ExemplarPool& pool, const ExemplarList& region, uint32_t* scratch,
                             uint16_t scratch_capacity, uint16_t min_side, SplitSearch search, Prng& prng);
};

}  // namespace cbla
