// Least-squares prediction model of one region: S(t+1) ≈ Wᵀ x with
// x = [1, SM(t) normalised to [0, 1]].
//
// The region keeps only sufficient statistics, A = Σ x xᵀ (upper triangle) and
// B = Σ x yᵀ, in a caller-owned float span, updated by every append and every
// eviction; W is solved on demand, centred on the region's mean, by Cholesky
// with a ridge relative to each input's spread in the region (so narrow
// regions are not flattened). Memory is independent of the number of exemplars.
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
// Least squares with the bias unregularised and each slope's ridge equal to
// `ridge` × that input's centred sum of squares; W is features × outputs
// (row = feature, row 0 = bias). Returns false (W = 0) when there is no
// sample, or when the solution is not finite.
[[nodiscard]] bool solve(const float* stats, uint8_t features, uint8_t outputs, float ridge, float* weights);
// The prediction of solve()'s weights at x (features values, x[0] = 1),
// without solving for them: one triangular solve for all outputs. False
// (y untouched) where solve() would fail.
[[nodiscard]] bool predict_at(const float* stats, uint8_t features, uint8_t outputs, float ridge, const float* x,
                              float* y);
void predict(const float* weights, uint8_t features, uint8_t outputs, const float* x, float* y);

}  // namespace linear_model
}  // namespace cbla
