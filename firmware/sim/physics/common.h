// Shared helpers for the physical models of the simulator.
//
// Conventions used by every model in this directory:
// - Virtual time is float seconds. The simulator derives t_s from an integer
//   tick counter (never by summing dt_s), so t_s carries no accumulated
//   rounding; float resolves 1 ms up to ~4.6 h and 8 ms at ~24 h.
// - `update(t_s, dt_s, ...)` advances the physical state from t_s - dt_s to
//   t_s; `read_*()` performs one sensor conversion and draws fresh
//   measurement noise on every call (a real ADC sample is a new sample).
// - Each model owns two Prng streams derived from its seed: one for the
//   process (drift) and one for measurement noise, so sampling a sensor more
//   or less often does not change the physical trajectory.
// - Params structs have documented defaults and a validate() returning an
//   error message or nullptr; constructors throw std::invalid_argument on
//   invalid params (native code only; validate first to report nicely).
#pragma once
#include <cmath>
#include <cstdint>
#include <limits>

#include "cbla/prng.h"

namespace cbla::physics {

constexpr float kPi = 3.14159265f;
constexpr uint16_t kAdcMax = 4095U;  // 12-bit ADC full scale (Teensy 3.1)

// Distance meaning "no occupant" (nothing seen / nobody near).
constexpr float kNoOccupant = std::numeric_limits<float>::infinity();

// Streams so that the process and measurement generators of one model never
// share a sequence even for the same seed.
constexpr uint64_t kProcessStream = 0x5151aa01ULL;
constexpr uint64_t kMeasureStream = 0x7a7a3302ULL;

inline float deg_to_rad(float deg) { return deg * (kPi / 180.0f); }
inline float rad_to_deg(float rad) { return rad * (180.0f / kPi); }

inline float clampf(float v, float lo, float hi) { return v < lo ? lo : (v > hi ? hi : v); }

inline bool finite(float v) { return std::isfinite(v); }

// Cubic smoothstep of x over [0, 1]: 0 below, 1 above, C1-continuous.
inline float smoothstep01(float x) {
  const float u = clampf(x, 0.0f, 1.0f);
  return u * u * (3.0f - 2.0f * u);
}

// One 12-bit ADC conversion of an analog level expressed in counts:
// rounded to the nearest code, clamped to [0, 4095].
inline uint16_t adc_quantise(float counts) {
  if (!(counts > 0.0f)) return 0U;  // also catches NaN
  if (counts >= static_cast<float>(kAdcMax)) return kAdcMax;
  return static_cast<uint16_t>(counts + 0.5f);
}

}  // namespace cbla::physics
