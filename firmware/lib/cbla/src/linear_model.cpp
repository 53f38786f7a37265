#include "cbla/linear_model.h"

#include <cmath>

namespace cbla {
namespace linear_model {

namespace {
// Variance (in units of the normalised input range squared) below which an
// input is treated as constant in a region.
constexpr float kMinInputVariance = 1e-8f;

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
  const float* b = stats + tri;
  const float n = stats[0];
  for (uint16_t k = 0; k < static_cast<uint16_t>(features * outputs); ++k) weights[k] = 0.0f;
  if (!(n >= 1.0f)) return false;  // no data: the caller decides what an empty model predicts
  const float inv_n = 1.0f / n;
  // Solve in coordinates centred on the region's own mean: the bias becomes
  // the mean output, and the slopes come from the centred covariance. The
  // ridge is relative to each input's spread in this region, so a narrow
  // region is shrunk no more than a wide one (an absolute ridge on inputs
  // normalised to the whole range would flatten the slope of a region a few
  // percent wide and leave it with an error well above the noise).
  const uint8_t p = static_cast<uint8_t>(features - 1U);
  float mu[kMaxFeatures] = {};
  for (uint8_t j = 0; j < p; ++j) mu[j] = stats[tri_index(0, static_cast<uint8_t>(j + 1U), features)] * inv_n;
  float c[kMaxFeatures][kMaxFeatures] = {};
  bool informative[kMaxFeatures] = {};
  for (uint8_t i = 0; i < p; ++i) {
    for (uint8_t j = i; j < p; ++j) {
      const float a = stats[tri_index(static_cast<uint8_t>(i + 1U), static_cast<uint8_t>(j + 1U), features)];
      c[i][j] = a - n * mu[i] * mu[j];
      c[j][i] = c[i][j];
    }
    // Below this spread (a standard deviation of ~1e-4 of the input's range,
    // under the 12-bit quantisation step) an input carries no information
    // here, only round-off: its weight stays zero.
    informative[i] = c[i][i] > n * kMinInputVariance;
  }
  for (uint8_t i = 0; i < p; ++i) {
    for (uint8_t j = 0; j < p; ++j) {
      if (!informative[i] || !informative[j]) c[i][j] = (i == j) ? 1.0f : 0.0f;
    }
    if (informative[i]) c[i][i] += ridge * c[i][i];
  }
  // Cholesky C = L Lᵀ in place (lower triangle).
  float l[kMaxFeatures][kMaxFeatures] = {};
  for (uint8_t j = 0; j < p; ++j) {
    float diag = c[j][j];
    for (uint8_t k = 0; k < j; ++k) diag -= l[j][k] * l[j][k];
    // Collinear inputs leave only the ridge on the pivot; keep it positive.
    const float floor = 1e-6f * (c[j][j] > 0.0f ? c[j][j] : 1.0f);
    if (!(diag > floor)) diag = floor;
    const float ljj = std::sqrt(diag);
    l[j][j] = ljj;
    for (uint8_t i = static_cast<uint8_t>(j + 1U); i < p; ++i) {
      float v = c[i][j];
      for (uint8_t k = 0; k < j; ++k) v -= l[i][k] * l[j][k];
      l[i][j] = v / ljj;
    }
  }
  bool ok = true;
  for (uint8_t o = 0; o < outputs; ++o) {
    const float y_mean = b[o] * inv_n;
    float z[kMaxFeatures] = {};
    for (uint8_t i = 0; i < p; ++i) {  // L z = centred Σ x y
      float v = informative[i] ? b[(i + 1U) * outputs + o] - n * mu[i] * y_mean : 0.0f;
      for (uint8_t k = 0; k < i; ++k) v -= l[i][k] * z[k];
      z[i] = v / l[i][i];
    }
    float bias = y_mean;
    for (int i = p - 1; i >= 0; --i) {  // Lᵀ w = z
      float v = z[i];
      for (uint8_t k = static_cast<uint8_t>(i + 1); k < p; ++k) v -= l[k][i] * weights[(k + 1U) * outputs + o];
      v /= l[i][i];
      if (!std::isfinite(v)) {
        v = 0.0f;
        ok = false;
      }
      weights[(i + 1) * outputs + o] = v;
      bias -= v * mu[i];
    }
    if (!std::isfinite(bias)) {
      bias = 0.0f;
      ok = false;
    }
    weights[o] = bias;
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
