// Least-squares prediction model of one region: S(t+1) ≈ Wᵀ x with
// x = [1, SM(t) normalised to [0, 1]].
//
// The region keeps only sufficient statistics in a caller-owned float span,
// updated by every append and every eviction: the count, the means of the
// inputs and outputs, and the centred co-moments (Welford's form). Raw sums
// Σ x xᵀ would not do in 32-bit floats: an input that sits at a third of its
// range and moves by one count (a light sensor at rest) has a spread of
// 6·10⁻⁷ of its sum of squares, a few float roundings; after some hundred
// additions and removals nothing of it is left, and the slopes solved from
// what is (exp2's resting Protocell) reached 10¹⁰. W is solved on demand by
// Cholesky with a ridge relative to each input's spread in the region (so
// narrow regions are not flattened). Memory is independent of the number of
// exemplars.
//
// Layout, p = features − 1 inputs, O = outputs, t = features (features + 1) / 2:
//   [0]                        n
//   [tri(0, j)], 1 ≤ j ≤ p     mean of input j
//   [tri(i, j)], 1 ≤ i ≤ j     Σ (x_i − μ_i)(x_j − μ_j)
//   [t + o]                    mean of output o
//   [t + i·O + o], i ≥ 1       Σ (x_i − μ_i)(y_o − ȳ_o)
// (tri: the row-major upper triangle of a features × features matrix.)
#pragma once
#include <cstdint>

#include "cbla/limits.h"

namespace cbla {

namespace linear_model {

// Floats of statistics for `features` inputs (bias included) and `outputs`.
constexpr uint16_t stats_size(uint8_t features, uint8_t outputs) {
  return static_cast<uint16_t>(features * (features + 1) / 2 + features * outputs);
}

// Position of entry (i, j), i <= j, of the row-major upper triangle of an
// n × n matrix: the statistics' layout (above), and the order of the split's
// integer sums.
constexpr uint16_t tri_index(uint8_t i, uint8_t j, uint8_t n) {
  return static_cast<uint16_t>(i * n - i * (i - 1) / 2 + (j - i));
}

void clear(float* stats, uint8_t features, uint8_t outputs);
// weight > 0 adds the sample, < 0 removes it (a sample that was added).
void accumulate(float* stats, uint8_t features, uint8_t outputs, const float* x, const float* y, float weight);
// Sets the statistics of n samples from their moments, computed elsewhere
// (exactly, from fixed-point exemplars): mean_x p values, mean_y O,
// comoments the upper triangle of the inputs' centred co-moments row by row
// (p (p + 1) / 2), cross p × O row-major.
void set_moments(float* stats, uint8_t features, uint8_t outputs, float n, const float* mean_x, const float* mean_y,
                 const float* comoments, const float* cross);
// Sample count as seen by the statistics.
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
// True when input `input` (1-based, as in x) at value x lies beyond every
// sample the statistics hold: no sample of n can be farther from their mean
// than σ·√(n − 1) (Samuelson's inequality), so |x − μ| above that is outside
// their span for certain. Within it a slope fitted on noise moves the
// prediction by about one residual σ at most (its standard error is
// σ_res / (σ_x √n)); beyond it the error grows without bound.
bool beyond_samples(const float* stats, uint8_t features, uint8_t input, float x);

}  // namespace linear_model
}  // namespace cbla
