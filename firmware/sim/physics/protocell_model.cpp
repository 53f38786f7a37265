#include "physics/protocell_model.h"

#include <stdexcept>

namespace cbla::physics {

const char* ProtocellParams::validate() const {
  if (!finite(x_m) || !finite(y_m)) return "protocell position must be finite";
  if (!finite(ambient_counts) || ambient_counts < 0.0f || ambient_counts > 4095.0f)
    return "protocell ambient_counts must be in [0, 4095]";
  if (!finite(drift_sigma_counts) || drift_sigma_counts < 0.0f) return "protocell drift_sigma_counts must be >= 0";
  if (!finite(drift_tau_s) || drift_tau_s <= 0.0f) return "protocell drift_tau_s must be > 0";
  if (!finite(drift_sine_amplitude_counts)) return "protocell drift_sine_amplitude_counts must be finite";
  if (!finite(drift_sine_period_s) || drift_sine_period_s <= 0.0f) return "protocell drift_sine_period_s must be > 0";
  if (!finite(led_max_counts) || led_max_counts < 0.0f) return "protocell led_max_counts must be >= 0";
  if (!finite(led_gamma) || led_gamma < 0.2f || led_gamma > 5.0f) return "protocell led_gamma must be in [0.2, 5]";
  if (!finite(noise_floor_counts) || noise_floor_counts < 0.0f) return "protocell noise_floor_counts must be >= 0";
  if (!finite(noise_per_count) || noise_per_count < 0.0f) return "protocell noise_per_count must be >= 0";
  if (!finite(occupant_shift_counts)) return "protocell occupant_shift_counts must be finite";
  if (!finite(occupant_range_m) || occupant_range_m <= 0.0f) return "protocell occupant_range_m must be > 0";
  if (!finite(room_lux) || room_lux < 0.0f || room_lux > 100000.0f) return "protocell room_lux must be in [0, 100000]";
  if (!finite(room_drift_sigma_lux) || room_drift_sigma_lux < 0.0f)
    return "protocell room_drift_sigma_lux must be >= 0";
  if (!finite(room_sine_amplitude_lux)) return "protocell room_sine_amplitude_lux must be finite";
  if (!finite(occupant_shade_fraction) || occupant_shade_fraction < 0.0f || occupant_shade_fraction > 1.0f)
    return "protocell occupant_shade_fraction must be in [0, 1]";
  if (!finite(led_full_lux) || led_full_lux < 0.0f || led_full_lux > 100000.0f)
    return "protocell led_full_lux must be in [0, 100000]";
  if (!finite(pwm_hz) || pwm_hz <= 0.0f) return "protocell pwm_hz must be > 0";
  if (!finite(cds_r10_ohm) || cds_r10_ohm <= 0.0f) return "protocell cds_r10_ohm must be > 0";
  if (!finite(cds_gamma) || cds_gamma < 0.2f || cds_gamma > 1.5f) return "protocell cds_gamma must be in [0.2, 1.5]";
  if (!finite(cds_dark_ohm) || cds_dark_ohm <= cds_r10_ohm) return "protocell cds_dark_ohm must exceed cds_r10_ohm";
  if (!finite(cds_rise_s) || cds_rise_s <= 0.0f || !finite(cds_decay_s) || cds_decay_s <= 0.0f)
    return "protocell cds_rise_s and cds_decay_s must be > 0";
  if (!finite(divider_ohm) || divider_ohm <= 0.0f) return "protocell divider_ohm must be > 0";
  if (!finite(adc_noise_counts) || adc_noise_counts < 0.0f) return "protocell adc_noise_counts must be >= 0";
  if (band_enabled) {
    if (!finite(band_lo_duty) || !finite(band_hi_duty) || band_lo_duty < 0.0f || band_hi_duty > 100.0f ||
        band_lo_duty > band_hi_duty)
      return "protocell band duties must satisfy 0 <= lo <= hi <= 100";
    if (!finite(band_min_counts) || !finite(band_max_counts) || band_min_counts < 0.0f || band_max_counts > 4095.0f ||
        band_min_counts > band_max_counts)
      return "protocell band counts must satisfy 0 <= min <= max <= 4095";
  }
  return nullptr;
}

ProtocellModel::ProtocellModel(const ProtocellParams& params, uint64_t seed)
    : params_(params), process_(seed, kProcessStream), measure_(seed, kMeasureStream) {
  if (const char* err = params_.validate()) throw std::invalid_argument(err);
  // Start the walk from its stationary distribution so there is no transient.
  walk_counts_ = drift_sigma() * process_.gaussian();
  cell_lux_ = target_lux();  // powered up in a steady room, LED off
}

void ProtocellModel::set_duty(float duty_pct) { duty_ = std::isnan(duty_pct) ? 0.0f : clampf(duty_pct, 0.0f, 100.0f); }

void ProtocellModel::update(float t_s, float dt_s, const Occupants* room) {
  if (finite(t_s)) t_s_ = t_s;
  if (finite(dt_s) && dt_s > 0.0f) {
    // Exact discretisation of an Ornstein-Uhlenbeck process: the walk keeps
    // std drift_sigma_counts whatever the step size.
    const float a = std::exp(-dt_s / params_.drift_tau_s);
    walk_counts_ = a * walk_counts_ + drift_sigma() * std::sqrt(1.0f - a * a) * process_.gaussian();
  }
  occupant_counts_ = 0.0f;
  shade_fraction_ = 0.0f;
  if (room != nullptr) {
    const float d = room->nearest_distance(params_.x_m, params_.y_m, t_s_);
    if (d < params_.occupant_range_m) {
      const float nearness = 1.0f - d / params_.occupant_range_m;
      occupant_counts_ = params_.occupant_shift_counts * nearness;
      shade_fraction_ = params_.occupant_shade_fraction * nearness;
    }
  }
  if (!params_.linear_response && finite(dt_s) && dt_s > 0.0f) {
    // The cell's first-order response, exact for a light held over dt_s;
    // CdS cells answer more slowly to darkening than to brightening.
    const float target = target_lux();
    const float tau = target > cell_lux_ ? params_.cds_rise_s : params_.cds_decay_s;
    cell_lux_ += (target - cell_lux_) * (1.0f - std::exp(-dt_s / tau));
  }
}

float ProtocellModel::led_contribution(float duty_pct) const {
  const float u = clampf(duty_pct, 0.0f, 100.0f) / 100.0f;
  if (u <= 0.0f) return 0.0f;
  if (!params_.linear_response) return params_.led_full_lux * u;  // PWM: mean light linear in duty
  return params_.led_max_counts * std::pow(u, params_.led_gamma);
}

float ProtocellModel::ambient_level() const {
  const float phase = std::sin(2.0f * kPi * t_s_ / params_.drift_sine_period_s);
  if (!params_.linear_response) {
    const float room = params_.room_lux + walk_counts_ + params_.room_sine_amplitude_lux * phase;
    return room > 0.0f ? room * (1.0f - shade_fraction_) : 0.0f;
  }
  return params_.ambient_counts + walk_counts_ + params_.drift_sine_amplitude_counts * phase + occupant_counts_;
}

float ProtocellModel::divider_counts(float cell_lux) const {
  // Photoconductor law R = R10 (E / 10 lx)^-gamma, leaking through its dark
  // resistance, on the high side of the divider.
  float r_cell = params_.cds_dark_ohm;
  if (cell_lux > 0.0f) {
    const float r_light = params_.cds_r10_ohm * std::pow(cell_lux / 10.0f, -params_.cds_gamma);
    r_cell = 1.0f / (1.0f / r_light + 1.0f / params_.cds_dark_ohm);
  }
  return static_cast<float>(kAdcMax) * params_.divider_ohm / (params_.divider_ohm + r_cell);
}

float ProtocellModel::steady_counts(float duty_pct, float room_lux) const {
  if (params_.linear_response) return room_lux + led_contribution(duty_pct);
  return divider_counts(room_lux + led_contribution(duty_pct));
}

float ProtocellModel::expected_counts() const {
  if (params_.linear_response) return ambient_level() + led_contribution(duty_);
  return divider_counts(cell_lux_);
}

float ProtocellModel::ripple_pp_lux() const {
  // A first-order cell much slower than the PWM period T rises by
  // L (1 - D) D T / tau during each on-time and falls back during the off-time.
  const float d = duty_ / 100.0f;
  return params_.led_full_lux * d * (1.0f - d) / (params_.pwm_hz * params_.cds_rise_s);
}

float ProtocellModel::noise_sigma() const {
  if (params_.linear_response) return params_.noise_floor_counts + params_.noise_per_count * led_contribution(duty_);
  // The ripple read at a uniformly random phase is uniform over its span.
  const float ripple_sd_lux = ripple_pp_lux() / std::sqrt(12.0f);
  const float h = 0.5f;
  const float slope = (divider_counts(cell_lux_ + h) - divider_counts(cell_lux_ - h)) / (2.0f * h);
  const float ripple_sd = slope * ripple_sd_lux;
  return std::sqrt(params_.adc_noise_counts * params_.adc_noise_counts + ripple_sd * ripple_sd);
}

bool ProtocellModel::in_unlearnable_band() const {
  return params_.band_enabled && duty_ >= params_.band_lo_duty && duty_ <= params_.band_hi_duty;
}

uint16_t ProtocellModel::read_counts() {
  if (in_unlearnable_band()) return adc_quantise(measure_.uniform(params_.band_min_counts, params_.band_max_counts));
  if (params_.linear_response) return adc_quantise(expected_counts() + noise_sigma() * measure_.gaussian());
  const float ripple = ripple_pp_lux() * (measure_.uniform(0.0f, 1.0f) - 0.5f);
  return adc_quantise(divider_counts(cell_lux_ + ripple) + params_.adc_noise_counts * measure_.gaussian());
}

}  // namespace cbla::physics
