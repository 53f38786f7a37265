// Least-squares prediction model of one region: S(t+1) ≈ Wᵀ x with
// x = [1, SM(t) normalised to [0, 1]].
//
// The region keeps only sufficient statistics, A = Σ x xᵀ (upper triangle) and
// B = Σ x yᵀ, in a caller-owned float span, updated by every append and every
// eviction; W is solved on demand by Cholesky with a small ridge on the
// non-bias weights. Memory is independent of the number of exemplars.
#pragma once
#include <cstdint>

#include "cbla/limits.h"

namespace cbla {

namespace linear_model {

// Floats of statistics for `features` inputs (bias included) and `outputs`.
constexpr uint16_t stats_size(uint8_t features, uint8_t outputs) {
  return static_cast<uint16_t>(features * (features + 1) / 2 + features * outputs);
}

void clear(float* stats, uint8_t features, uint8_t outputs);
// weight +1 adds the sample, -1 removes it.
void accumulate(float* stats, uint8_t features, uint8_t outputs, const float* x, const float* y, float weight);
// Sample count as seen by the statistics (A[0][0]).
float count(const float* stats);
// Solves (A + ridge·I') W = B; W is features × outputs (row = feature).
// Returns false only when the system is unusable even after regularisation.
bool solve(const float* stats, uint8_t features, uint8_t outputs, float ridge, float* weights);
void predict(const float* weights, uint8_t features, uint8_t outputs, const float* x, float* y);

}  // namespace linear_model
}  // namespace cbla
