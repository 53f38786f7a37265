// Protocell: a high-power LED and the ambient light sensor beside it.
//
// reading = ambient(t) + led(duty) + noise, one 12-bit conversion per read.
//   ambient(t) = ambient_counts + mean-reverting random walk (OU process)
//              + optional slow sinusoid + occupant shading (nearby body).
//   led(d)     = led_max_counts * (d / 100)^led_gamma          (monotone)
//   noise      ~ N(0, sigma), sigma = noise_floor_counts + noise_per_count * led(d)
// so dim settings are easy to predict and bright ones hard (experiment 1).
// Inside the optional "unlearnable band" of duties the reading is uniform
// noise over [band_min_counts, band_max_counts] instead.
#pragma once
#include <cstdint>

#include "physics/common.h"
#include "physics/occupants.h"

namespace cbla::physics {

struct ProtocellParams {
  float x_m = 0.0f;  // position in the room, for occupant shading
  float y_m = 0.0f;

  float ambient_counts = 400.0f;             // counts, LED off, dim gallery
  float drift_sigma_counts = 5.0f;           // counts, stationary std of the random walk
  float drift_tau_s = 120.0f;                // s, mean-reversion time of the walk
  float drift_sine_amplitude_counts = 0.0f;  // counts, optional slow swing (off)
  float drift_sine_period_s = 600.0f;        // s

  float led_max_counts = 3200.0f;  // counts added at duty 100
  float led_gamma = 1.0f;          // curvature of the duty->light curve; 1 = linear, as PWM dimming is

  float noise_floor_counts = 2.0f;    // counts, sigma at duty 0
  float noise_per_count = 0.018125f;  // sigma growth per count of LED light (60 at duty 100)

  float occupant_shift_counts = -40.0f;  // counts, ambient change with a body at 0 m
  float occupant_range_m = 1.0f;         // m, shading fades linearly to 0 here

  bool band_enabled = false;     // unlearnable band off by default
  float band_lo_duty = 40.0f;    // duty %, inclusive
  float band_hi_duty = 60.0f;    // duty %, inclusive
  float band_min_counts = 0.0f;  // uniform noise range inside the band
  float band_max_counts = 4095.0f;

  const char* validate() const;
};

class ProtocellModel {
 public:
  explicit ProtocellModel(const ProtocellParams& params = ProtocellParams{}, uint64_t seed = 1U);

  // LED duty in percent; clamped to [0, 100], NaN treated as 0.
  void set_duty(float duty_pct);
  float duty() const { return duty_; }

  // Advance the ambient light to t_s (dt_s = time since the last update).
  // `room` (optional) provides occupant shading.
  void update(float t_s, float dt_s, const Occupants* room = nullptr);

  // One ADC conversion: 0..4095, fresh noise each call.
  uint16_t read_counts();

  // Noise-free quantities, for tests, plots and documentation.
  float led_contribution(float duty_pct) const;
  float ambient_level() const;  // counts, drift and occupant included
  float expected_counts() const { return ambient_level() + led_contribution(duty_); }
  float noise_sigma() const { return params_.noise_floor_counts + params_.noise_per_count * led_contribution(duty_); }
  bool in_unlearnable_band() const;
  const ProtocellParams& params() const { return params_; }

 private:
  ProtocellParams params_;
  Prng process_;
  Prng measure_;
  float duty_ = 0.0f;
  float t_s_ = 0.0f;
  float walk_counts_ = 0.0f;      // OU state
  float occupant_counts_ = 0.0f;  // current shading term
};

}  // namespace cbla::physics
