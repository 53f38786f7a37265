// Protocell: a high-power LED and the ambient light sensor beside it.
//
// Default light path (docs/physics.md, "Protocell"), part by part:
//   light at the sensor  E = room(t) + led_full_lux * duty/100        (lux)
//     room(t) = room_lux + mean-reverting random walk (OU) + optional slow
//               sinusoid, minus the share a nearby body shades off;
//     the LED is PWM-dimmed at pwm_hz, so its mean light is linear in duty.
//   CdS photoresistor (GL5528 class): its illuminance follows E with the
//     datasheet's rise / decay times; R = cds_r10_ohm * (E / 10 lux)^-cds_gamma,
//     in parallel with its dark resistance. Its slowness averages the PWM:
//     what is left is a small ripple, read at a random phase.
//   divider: the cell from the 3.3 V reference to the ADC pin, divider_ohm to
//     ground, so counts = 4095 * divider / (divider + R) (ratiometric).
//   ADC: one 12-bit conversion with adc_noise_counts of noise.
// `linear_response` selects the earlier abstract path instead:
//   reading = ambient_counts(t) + led_max_counts * (d/100)^led_gamma + noise,
//   sigma = noise_floor_counts + noise_per_count * led(d).
// Inside the optional "unlearnable band" of duties the reading is uniform
// noise over [band_min_counts, band_max_counts] on either path.
#pragma once
#include <cstdint>

#include "physics/common.h"
#include "physics/occupants.h"

namespace cbla::physics {

struct ProtocellParams {
  float x_m = 0.0f;  // position in the room, for occupant shading
  float y_m = 0.0f;

  // --- default path: LED, CdS cell in a divider, ADC (sources in docs/physics.md) ---
  float room_lux = 50.0f;                // lux at the sensor from the room: a dim gallery
  float room_drift_sigma_lux = 0.6f;     // lux, stationary std of the room's random walk
  float room_sine_amplitude_lux = 0.0f;  // lux, optional slow swing (off); period drift_sine_period_s
  float occupant_shade_fraction = 0.1f;  // share of the room light a body at 0 m shades off
  float led_full_lux = 500.0f;           // lux the LED adds at the sensor at duty 100
  float pwm_hz = 8789.0f;                // LED PWM frequency (FTM0, 12-bit, 72 MHz core)
  float cds_r10_ohm = 15000.0f;          // cell resistance at 10 lux (GL5528: 10-20 kOhm)
  float cds_gamma = 0.6f;                // log10(R10 / R100) (GL5528: 0.6)
  float cds_dark_ohm = 1.0e6f;           // dark resistance (GL5528: >= 1 MOhm)
  float cds_rise_s = 0.020f;             // response time, light rising (GL5528: 20 ms)
  float cds_decay_s = 0.030f;            // response time, light falling (GL5528: 30 ms)
  float divider_ohm = 2700.0f;           // fixed resistor to ground (E12 nearest sqrt(R(50 lx) R(550 lx)))
  float adc_noise_counts = 1.0f;         // counts rms, 12-bit read with 4-sample hardware averaging
  bool linear_response = false;          // true: the abstract linear path below instead

  // --- linear_response path ---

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
  // Linear path: led_contribution / ambient_level in counts. Default path:
  // led_contribution in lux at the sensor, ambient_level the room's lux.
  float led_contribution(float duty_pct) const;
  float ambient_level() const;  // drift and occupant included
  // Counts the ADC would read without noise, now (the cell's lag included).
  float expected_counts() const;
  // Settled reading without noise for a duty and room light (default path).
  float steady_counts(float duty_pct, float room_lux) const;
  // Counts the divider gives for an illuminance on the cell (default path).
  float divider_counts(float cell_lux) const;
  // Standard deviation of one reading (ADC noise and, on the default path,
  // the PWM ripple left after the cell's lag, at the present duty).
  float noise_sigma() const;
  float cell_lux() const { return cell_lux_; }
  bool in_unlearnable_band() const;
  const ProtocellParams& params() const { return params_; }
  // A scenario event: the room's light is switched to `lux` (the drift and
  // the sensor's response go on as before). Default light path only.
  void set_room_lux(float lux) { params_.room_lux = lux; }

 private:
  ProtocellParams params_;
  Prng process_;
  Prng measure_;
  float duty_ = 0.0f;
  float t_s_ = 0.0f;
  float walk_counts_ = 0.0f;      // OU state (counts on the linear path, lux on the default one)
  float occupant_counts_ = 0.0f;  // current shading term (counts, linear path)
  float shade_fraction_ = 0.0f;   // share of the room light shaded off now (default path)
  float cell_lux_ = 0.0f;         // illuminance the CdS cell has responded to so far

  float drift_sigma() const {
    return params_.linear_response ? params_.drift_sigma_counts : params_.room_drift_sigma_lux;
  }
  float target_lux() const { return ambient_level() + led_contribution(duty_); }
  float ripple_pp_lux() const;
};

}  // namespace cbla::physics
