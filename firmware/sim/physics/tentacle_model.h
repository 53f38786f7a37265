// Tentacle: two SMA wires pull a lever that moves a frond; an ADXL345
// accelerometer rides on the frond.
//
// Per wire (lumped first-order thermal model, Joule heating + Newtonian cooling):
//   dT/dt = (ambient_c + duty * full_drive_rise_c - T) / thermal_tau_s
//   contraction = smoothstep((T - transform_start_c) / (transform_finish_c - transform_start_c))
// Frond pose (two angles, second-order spring-damper towards a target):
//   lateral  target = lateral_gain_deg  * (c_left - c_right)     (+ = left)
//   lowering target = rest_lowering_deg + lowering_gain_deg * (c_left + c_right) / 2
//   q'' = w^2 (target - q) - 2 zeta w q',  w = 2 pi natural_freq_hz
// Accelerometer (sensor axes = frond axes), specific force in g:
//   ( -sin(lat) cos(low) - L lat''/g,  sin(low) + L low''/g,  cos(lat) cos(low) )
// then 256 LSB/g (ADXL345, +-2 g, full resolution: 10-bit, -512..511) plus
// gaussian vibration noise per axis.
#pragma once
#include <cstddef>
#include <cstdint>

#include "physics/common.h"

namespace cbla::physics {

constexpr float kAdxl345LsbPerG = 256.0f;  // ADXL345 full resolution, 3.9 mg/LSB
constexpr int16_t kAdxl345Min = -512;      // +-2 g range in full resolution = 10 bits
constexpr int16_t kAdxl345Max = 511;
constexpr float kStandardGravity = 9.80665f;  // m/s^2

enum class TentacleAction : uint8_t { kRest = 0, kLeft = 1, kRight = 2, kCentre = 3 };
enum class SmaWire : uint8_t { kLeft = 0, kRight = 1 };

struct TentacleParams {
  // SMA wire thermal model (both wires alike).
  float ambient_c = 22.0f;           // degC, room temperature
  float thermal_tau_s = 8.0f;        // s, heating and cooling time constant
  float full_drive_rise_c = 150.0f;  // degC above ambient if driven at duty 1 forever
  float transform_start_c = 45.0f;   // degC, contraction begins
  float transform_finish_c = 75.0f;  // degC, contraction complete

  // Frond mechanics.
  float rest_lowering_deg = 0.0f;   // deg, frond tilt with both wires relaxed
  float lateral_gain_deg = 25.0f;   // deg sideways for one wire fully contracted
  float lowering_gain_deg = 30.0f;  // deg lowered with both wires contracted
  float natural_freq_hz = 1.0f;     // Hz, frond + lever oscillation
  float damping_ratio = 0.35f;      // -, slight overshoot (~30 % for a step)
  float sensor_arm_m = 0.2f;        // m, pivot to accelerometer (motion term)

  // Accelerometer.
  float accel_noise_counts = 2.0f;  // counts (LSB) rms per axis: sensor + frond vibration

  // Disturbance of the cluster's IR sensor by the frond.
  float ir_counts_per_deg = 1.0f;    // counts per degree of deflection from rest
  float ir_counts_per_deg_s = 0.2f;  // counts per deg/s of frond speed

  float max_substep_s = 0.005f;  // s, integration step bound (stable for w*h << 1)

  const char* validate() const;
};

struct AccelCounts {
  int16_t x = 0;
  int16_t y = 0;
  int16_t z = 0;
};

struct AccelMean {  // counts, averaged
  float x = 0.0f;
  float y = 0.0f;
  float z = 0.0f;
};

class TentacleModel {
 public:
  explicit TentacleModel(const TentacleParams& params = TentacleParams{}, uint64_t seed = 1U);

  // Drive of each SMA wire as a duty in [0, 1] (PWM average); NaN = 0.
  void set_drive(float left_duty, float right_duty);
  // Convenience: rest = both off, left/right = that wire on, centre = both on.
  void set_action(TentacleAction action);
  float drive(SmaWire w) const { return drive_[index(w)]; }

  void update(float t_s, float dt_s);

  // One accelerometer sample (fresh noise each call).
  AccelCounts read_accel();

  // Noise-free state, for tests and the IR coupling.
  float wire_temp_c(SmaWire w) const { return temp_c_[index(w)]; }
  float contraction(SmaWire w) const;  // 0..1
  float lateral_deg() const { return rad_to_deg(lat_); }
  float lowering_deg() const { return rad_to_deg(low_); }
  AccelMean expected_accel_counts() const;  // before noise and quantisation
  float ir_disturbance_counts() const;      // add to the IR sensor that sees this frond
  const TentacleParams& params() const { return params_; }

 private:
  static std::size_t index(SmaWire w) { return w == SmaWire::kLeft ? 0U : 1U; }
  void substep(float h);

  TentacleParams params_;
  Prng measure_;
  float drive_[2] = {0.0f, 0.0f};
  float temp_c_[2] = {0.0f, 0.0f};
  float lat_ = 0.0f, lat_v_ = 0.0f, lat_a_ = 0.0f;  // rad, rad/s, rad/s^2
  float low_ = 0.0f, low_v_ = 0.0f, low_a_ = 0.0f;
};

// Running mean of accelerometer samples (the Tentacle node's inputs are the
// mean x/y/z over its 12.5 s loop).
class AccelAverager {
 public:
  void reset() {
    n_ = 0U;
    sx_ = sy_ = sz_ = 0.0f;
  }
  void add(const AccelCounts& s);
  std::size_t count() const { return n_; }
  AccelMean mean() const;  // zeros if empty

 private:
  std::size_t n_ = 0U;
  float sx_ = 0.0f, sy_ = 0.0f, sz_ = 0.0f;
};

// Advance `model` from t0_s for duration_s with its current drive, sampling
// the accelerometer every sample_dt_s (after each step), and return the mean.
// duration_s / sample_dt_s is rounded to a whole number of samples (>= 1).
AccelMean sample_mean(TentacleModel& model, float t0_s, float duration_s, float sample_dt_s);

}  // namespace cbla::physics
