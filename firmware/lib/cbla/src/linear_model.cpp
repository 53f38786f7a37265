#include "cbla/linear_model.h"

#include <cmath>

#include "cbla/exact_divide.h"

// Eigen's configuration. This is the only file of the firmware that includes
// Eigen, so every build (CMake's native, fuzz and QEMU builds, PlatformIO's
// native and teensy31 envs) compiles Eigen with exactly these settings.
//   EIGEN_NO_MALLOC        an Eigen heap allocation is an assertion failure
//                          where assertions are on (native Debug builds); on
//                          the target the link check of tools/target.sh
//                          fails on malloc and operator new instead.
//   EIGEN_DONT_VECTORIZE,  no SIMD on the host either: the native builds and
//   EIGEN_MAX_ALIGN_BYTES  the Cortex-M4 (which has none) do the same float
//                          operations in the same order, so the native and
//                          target action digests agree bit for bit; nothing
//                          to align for, so no padded stack frames.
//   EIGEN_NO_DEBUG         on the board: Eigen's assertions would link
//                          assert() and with it stdio.
//   EIGEN_MPL2_ONLY        a compile error if an LGPL part of Eigen is used.
#ifndef EIGEN_NO_MALLOC
#define EIGEN_NO_MALLOC
#endif
#ifndef EIGEN_DONT_VECTORIZE
#define EIGEN_DONT_VECTORIZE
#endif
#ifndef EIGEN_MAX_ALIGN_BYTES
#define EIGEN_MAX_ALIGN_BYTES 0
#endif
#if defined(__MK20DX256__) && !defined(EIGEN_NO_DEBUG)
#define EIGEN_NO_DEBUG
#endif
#ifndef EIGEN_MPL2_ONLY
#define EIGEN_MPL2_ONLY
#endif
// Debian's libeigen3-dev in the CMake builds (Eigen3::Eigen); ArduinoEigen,
// the same Eigen 3.4.0 under ArduinoEigen/, in the PlatformIO builds.
#if __has_include(<ArduinoEigen/Eigen/Core>)
#include <ArduinoEigen/Eigen/Core>
#else
#include <Eigen/Core>
#endif

namespace cbla {
namespace linear_model {

namespace {
// Variance (in units of the normalised input range squared) below which an
// input is treated as constant in a region.
constexpr float kMinInputVariance = 1e-8f;
// A Cholesky pivot at or below this fraction of its diagonal entry is raised
// to it (collinear inputs leave only the ridge on the pivot, round-off can
// take even that away).
constexpr float kPivotFloor = 1e-6f;

// The centred system: one row and column per non-bias input, one right-hand
// side per output. Dynamic sizes within fixed maxima: the storage is on the
// stack, sized at compile time; only the used block is computed.
using Index = Eigen::Index;
using Square = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::ColMajor, kMaxInputs, kMaxInputs>;
using Vector = Eigen::Matrix<float, Eigen::Dynamic, 1, Eigen::ColMajor, kMaxInputs, 1>;
using Mask = Eigen::Array<bool, Eigen::Dynamic, 1, Eigen::ColMajor, kMaxInputs, 1>;
// The caller's spans: weights features × outputs (row = feature, row-major),
// a feature vector x = [1, SM].
using WeightMatrix = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor, kMaxFeatures, kMaxSensors>;
using Features = Eigen::Matrix<float, Eigen::Dynamic, 1, Eigen::ColMajor, kMaxFeatures, 1>;

static_assert(kMaxFeatures == kMaxInputs + 1, "the centred system drops the bias row");

// L Lᵀ = C in the lower triangle of `c`, in place (the strictly upper
// triangle is neither read nor written). Eigen's unblocked LLT, except that a
// pivot at or below the floor is raised to it where LLT would stop.
void factor_with_floor(Square& c) {
  const Index p = c.rows();
  for (Index j = 0; j < p; ++j) {
    float diag = c(j, j);
    if (j > 0) diag -= c.row(j).head(j).squaredNorm();
    const float floor = kPivotFloor * (c(j, j) > 0.0f ? c(j, j) : 1.0f);
    if (!(diag > floor)) diag = floor;
    const float ljj = std::sqrt(diag);
    c(j, j) = ljj;
    const Index below = p - j - 1;
    if (below == 0) continue;
    if (j > 0) c.col(j).tail(below).noalias() -= c.bottomLeftCorner(below, j).lazyProduct(c.row(j).head(j).transpose());
    for (Index i = j + 1; i < p; ++i) c(i, j) = exact_divide(c(i, j), ljj);  // = tail(below) /= ljj
  }
}

// C x = r for C = L Lᵀ, in place in `z` (L: the lower triangle of `l`), by
// forward and back substitution with Eigen's dot products. Eigen's
// triangular solvers keep, for run-time sizes, a heap fallback for large
// right-hand sides that the linker would pull in (free(), malloc()); a
// system of at most kMaxInputs rows never needs it. A weight that comes out
// non-finite is set to 0 before the rows above use it; returns false if any
// did.
bool substitute(const Square& l, Vector& z) {
  const Index p = l.rows();
  for (Index i = 0; i < p; ++i) {  // L y = r
    if (i > 0) z(i) -= l.row(i).head(i).dot(z.head(i));
    z(i) = exact_divide(z(i), l(i, i));
  }
  bool finite = true;
  for (Index i = p - 1; i >= 0; --i) {  // Lᵀ x = y
    const Index after = p - i - 1;
    if (after > 0) z(i) -= l.col(i).tail(after).dot(z.tail(after));
    z(i) = exact_divide(z(i), l(i, i));
    if (!std::isfinite(z(i))) {
      z(i) = 0.0f;
      finite = false;
    }
  }
  return finite;
}
}  // namespace

void clear(float* stats, uint8_t features, uint8_t outputs) {
  Eigen::Map<Eigen::VectorXf>(stats, stats_size(features, outputs)).setZero();
}

void accumulate(float* stats, uint8_t features, uint8_t outputs, const float* x, const float* y, float weight) {
  // Welford's update, forwards (add) and backwards (remove): the means move by
  // d / n', the co-moments by ±(n / n') d dᵀ with d = sample − old mean, so no
  // sum ever grows with the inputs' offset and nothing is subtracted from a
  // large sum to get a small spread.
  const uint8_t p = static_cast<uint8_t>(features - 1U);
  const uint16_t tri = static_cast<uint16_t>(features * (features + 1) / 2);
  const bool add = weight > 0.0f;
  const float n = stats[0];
  const float n_new = add ? n + 1.0f : n - 1.0f;
  if (!(n_new >= 1.0f)) {  // the last sample left: nothing remains
    clear(stats, features, outputs);
    return;
  }
  const float inv = exact_divide(1.0f, n_new);
  const float step = add ? inv : -inv;
  const float gain = add ? n * inv : -(n * inv);
  float dx[kMaxInputs] = {};
  float dy[kMaxSensors] = {};
  for (uint8_t j = 0; j < p; ++j) dx[j] = x[j + 1U] - stats[tri_index(0, static_cast<uint8_t>(j + 1U), features)];
  float* b = stats + tri;
  for (uint8_t o = 0; o < outputs; ++o) dy[o] = y[o] - b[o];
  for (uint8_t i = 0; i < p; ++i) {
    const float gi = gain * dx[i];
    const uint8_t row = static_cast<uint8_t>(i + 1U);
    for (uint8_t j = i; j < p; ++j) stats[tri_index(row, static_cast<uint8_t>(j + 1U), features)] += gi * dx[j];
    float* cross = b + row * outputs;
    for (uint8_t o = 0; o < outputs; ++o) cross[o] += gi * dy[o];
  }
  for (uint8_t j = 0; j < p; ++j) stats[tri_index(0, static_cast<uint8_t>(j + 1U), features)] += step * dx[j];
  for (uint8_t o = 0; o < outputs; ++o) b[o] += step * dy[o];
  stats[0] = n_new;
}

void set_moments(float* stats, uint8_t features, uint8_t outputs, float n, const float* mean_x, const float* mean_y,
                 const float* comoments, const float* cross) {
  const uint8_t p = static_cast<uint8_t>(features - 1U);
  const uint16_t tri = static_cast<uint16_t>(features * (features + 1) / 2);
  stats[0] = n;
  uint16_t k = 0;
  for (uint8_t i = 0; i < p; ++i) {
    const uint8_t row = static_cast<uint8_t>(i + 1U);
    stats[tri_index(0, row, features)] = mean_x[i];
    for (uint8_t j = i; j < p; ++j) stats[tri_index(row, static_cast<uint8_t>(j + 1U), features)] = comoments[k++];
  }
  float* b = stats + tri;
  for (uint8_t o = 0; o < outputs; ++o) b[o] = mean_y[o];
  for (uint8_t i = 0; i < p; ++i) {
    for (uint8_t o = 0; o < outputs; ++o) b[(i + 1U) * outputs + o] = cross[i * outputs + o];
  }
}

float count(const float* stats) { return stats[0]; }

namespace {
// The centred, ridged and factored system of a region's statistics, shared
// by solve() (all weights) and predict_at() (one point).
struct Centred {
  float n = 0.0f;
  Vector mu;
  Square c;  // L of L Lᵀ = C + ridge (lower triangle)
  Mask informative;
};

// False when there is no sample.
bool centre(const float* stats, uint8_t features, float ridge, Centred& s) {
  s.n = stats[0];
  if (!(s.n >= 1.0f)) return false;  // no data: the caller decides what an empty model predicts
  // Solve in coordinates centred on the region's own mean: the bias becomes
  // the mean output, and the slopes come from the centred covariance. The
  // ridge is relative to each input's spread in this region, so a narrow
  // region is shrunk no more than a wide one (an absolute ridge on inputs
  // normalised to the whole range would flatten the slope of a region a few
  // percent wide and leave it with an error well above the noise).
  const uint8_t p = static_cast<uint8_t>(features - 1U);
  s.mu.resize(p);
  for (uint8_t j = 0; j < p; ++j) s.mu(j) = stats[tri_index(0, static_cast<uint8_t>(j + 1U), features)];
  // C, the centred co-moments of the inputs, lower triangle only.
  Square& c = s.c;
  c.resize(p, p);
  for (uint8_t i = 0; i < p; ++i) {
    for (uint8_t j = 0; j <= i; ++j) {
      c(i, j) = stats[tri_index(static_cast<uint8_t>(j + 1U), static_cast<uint8_t>(i + 1U), features)];
    }
  }
  // Below this spread (a standard deviation of ~1e-4 of the input's range,
  // under the 12-bit quantisation step) an input carries no information
  // here, only round-off: its row and column become the identity's, its
  // right-hand side zero, so its weight stays zero.
  s.informative = c.diagonal().array() > s.n * kMinInputVariance;
  for (uint8_t i = 0; i < p; ++i) {
    if (s.informative(i)) {
      c(i, i) += ridge * c(i, i);
      continue;
    }
    c.row(i).head(i).setZero();
    c.col(i).tail(p - i - 1).setZero();
    c(i, i) = 1.0f;
  }
  factor_with_floor(c);
  return true;
}
}  // namespace

bool solve(const float* stats, uint8_t features, uint8_t outputs, float ridge, float* weights) {
  if (features == 0U || features > kMaxFeatures || outputs > kMaxSensors) return false;
  const uint16_t tri = static_cast<uint16_t>(features * (features + 1) / 2);
  const float* b = stats + tri;
  Eigen::Map<WeightMatrix> w(weights, features, outputs);
  w.setZero();
  Centred s;
  if (!centre(stats, features, ridge, s)) return false;
  const uint8_t p = static_cast<uint8_t>(features - 1U);
  bool ok = true;
  Vector z(p);
  for (uint8_t o = 0; o < outputs; ++o) {
    const float y_mean = b[o];
    for (uint8_t i = 0; i < p; ++i) z(i) = s.informative(i) ? b[(i + 1U) * outputs + o] : 0.0f;
    if (!substitute(s.c, z)) ok = false;  // C w = centred Σ x y
    float bias = y_mean - z.dot(s.mu);
    if (!std::isfinite(bias)) {
      bias = 0.0f;
      ok = false;
    }
    w(0, o) = bias;
    w.col(o).tail(p) = z;
  }
  return ok;
}

bool predict_at(const float* stats, uint8_t features, uint8_t outputs, float ridge, const float* x, float* y) {
  if (features == 0U || features > kMaxFeatures || outputs > kMaxSensors) return false;
  const uint16_t tri = static_cast<uint16_t>(features * (features + 1) / 2);
  const float* b = stats + tri;
  Centred s;
  if (!centre(stats, features, ridge, s)) return false;
  const uint8_t p = static_cast<uint8_t>(features - 1U);
  // ŷ_o = ȳ_o + wᵀ(x − μ) with C w = b_o, i.e. ȳ_o + b_oᵀ u with C u = x − μ:
  // one substitution for all outputs instead of one per output.
  Vector u(p);
  for (uint8_t i = 0; i < p; ++i) u(i) = s.informative(i) ? x[i + 1U] - s.mu(i) : 0.0f;
  if (!substitute(s.c, u)) return false;
  for (uint8_t o = 0; o < outputs; ++o) {
    float v = b[o];
    for (uint8_t i = 0; i < p; ++i) {
      if (s.informative(i)) v += u(i) * b[(i + 1U) * outputs + o];
    }
    if (!std::isfinite(v)) return false;
    y[o] = v;
  }
  return true;
}

bool beyond_samples(const float* stats, uint8_t features, uint8_t input, float x) {
  if (input == 0U || input >= features) return false;
  const float n = stats[0];
  if (!(n >= 1.0f)) return false;
  const float d = x - stats[tri_index(0, input, features)];
  // (x − μ)² > σ² (n − 1) with σ² = C / n, without a division.
  return d * d * n > stats[tri_index(input, input, features)] * (n - 1.0f);
}

void predict(const float* weights, uint8_t features, uint8_t outputs, const float* x, float* y) {
  const Eigen::Map<const WeightMatrix> w(weights, features, outputs);
  const Eigen::Map<const Features> xv(x, features);
  for (uint8_t o = 0; o < outputs; ++o) y[o] = w.col(o).dot(xv);
}

}  // namespace linear_model
}  // namespace cbla
