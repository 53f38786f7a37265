#include "cbla/linear_model.h"

#include <cmath>

namespace cbla {
namespace linear_model {

namespace {
inline uint16_t tri_index(uint8_t i, uint8_t j, uint8_t n) {
  // Row-major upper triangle, i <= j.
  return static_cast<uint16_t>(i * n - i * (i - 1) / 2 + (j - i));
}
}  // namespace

void clear(float* stats, uint8_t features, uint8_t outputs) {
  const uint16_t n = stats_size(features, outputs);
  for (uint16_t i = 0; i < n; ++i) stats[i] = 0.0f;
}

void accumulate(float* stats, uint8_t features, uint8_t outputs, const float* x, const float* y, float weight) {
  const uint16_t tri = static_cast<uint16_t>(features * (features + 1) / 2);
  for (uint8_t i = 0; i < features; ++i) {
    const float wx = weight * x[i];
    for (uint8_t j = i; j < features; ++j) stats[tri_index(i, j, features)] += wx * x[j];
    float* b = stats + tri + i * outputs;
    for (uint8_t o = 0; o < outputs; ++o) b[o] += wx * y[o];
  }
}

float count(const float* stats) { return stats[0]; }

bool solve(const float* stats, uint8_t features, uint8_t outputs, float ridge, float* weights) {
  if (features == 0U || features > kMaxFeatures || outputs > kMaxSensors) return false;
  const uint16_t tri = static_cast<uint16_t>(features * (features + 1) / 2);
  float l[kMaxFeatures][kMaxFeatures] = {};
  // Cholesky A' = L Lᵀ. The bias (feature 0) is not regularised, so a region
  // with few exemplars predicts their mean rather than shrinking towards 0.
  for (uint8_t j = 0; j < features; ++j) {
    float diag = stats[tri_index(j, j, features)] + (j == 0U ? 0.0f : ridge);
    for (uint8_t k = 0; k < j; ++k) diag -= l[j][k] * l[j][k];
    // A pivot this small means the direction carries no data; pin it so the
    // weight becomes zero instead of blowing up.
    if (!(diag > 1e-6f)) diag = 1e-6f;
    const float ljj = std::sqrt(diag);
    l[j][j] = ljj;
    for (uint8_t i = static_cast<uint8_t>(j + 1U); i < features; ++i) {
      float v = stats[tri_index(j, i, features)];
      for (uint8_t k = 0; k < j; ++k) v -= l[i][k] * l[j][k];
      l[i][j] = v / ljj;
    }
  }
  const float* b = stats + tri;
  bool ok = true;
  for (uint8_t o = 0; o < outputs; ++o) {
    float z[kMaxFeatures] = {};
    for (uint8_t i = 0; i < features; ++i) {  // L z = b
      float v = b[i * outputs + o];
      for (uint8_t k = 0; k < i; ++k) v -= l[i][k] * z[k];
      z[i] = v / l[i][i];
    }
    for (int i = features - 1; i >= 0; --i) {  // Lᵀ w = z
      float v = z[i];
      for (uint8_t k = static_cast<uint8_t>(i + 1); k < features; ++k) v -= l[k][i] * weights[k * outputs + o];
      if (!std::isfinite(v)) {
        v = 0.0f;
        ok = false;
      }
      weights[i * outputs + o] = v / l[i][i];
    }
  }
  return ok;
}

void predict(const float* weights, uint8_t features, uint8_t outputs, const float* x, float* y) {
  for (uint8_t o = 0; o < outputs; ++o) {
    float v = 0.0f;
    for (uint8_t i = 0; i < features; ++i) v += weights[i * outputs + o] * x[i];
    y[o] = v;
  }
}

}  // namespace linear_model
}  // namespace cbla
