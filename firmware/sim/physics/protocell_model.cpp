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
  walk_counts_ = params_.drift_sigma_counts * process_.gaussian();
}

void ProtocellModel::set_duty(float duty_pct) { duty_ = std::isnan(duty_pct) ? 0.0f : clampf(duty_pct, 0.0f, 100.0f); }

void ProtocellModel::update(float t_s, float dt_s, const Occupants* room) {
  if (finite(t_s)) t_s_ = t_s;
  if (finite(dt_s) && dt_s > 0.0f) {
    // Exact discretisation of an Ornstein-Uhlenbeck process: the walk keeps
    // std drift_sigma_counts whatever the step size.
    const float a = std::exp(-dt_s / params_.drift_tau_s);
    walk_counts_ = a * walk_counts_ + params_.drift_sigma_counts * std::sqrt(1.0f - a * a) * process_.gaussian();
  }
  occupant_counts_ = 0.0f;
  if (room != nullptr) {
    const float d = room->nearest_distance(params_.x_m, params_.y_m, t_s_);
    if (d < params_.occupant_range_m)
      occupant_counts_ = params_.occupant_shift_counts * (1.0f - d / params_.occupant_range_m);
  }
}

float ProtocellModel::led_contribution(float duty_pct) const {
  const float u = clampf(duty_pct, 0.0f, 100.0f) / 100.0f;
  if (u <= 0.0f) return 0.0f;
  return params_.led_max_counts * std::pow(u, params_.led_gamma);
}

float ProtocellModel::ambient_level() const {
  const float sine = params_.drift_sine_amplitude_counts * std::sin(2.0f * kPi * t_s_ / params_.drift_sine_period_s);
  return params_.ambient_counts + walk_counts_ + sine + occupant_counts_;
}

bool ProtocellModel::in_unlearnable_band() const {
  return params_.band_enabled && duty_ >= params_.band_lo_duty && duty_ <= params_.band_hi_duty;
}

uint16_t ProtocellModel::read_counts() {
  if (in_unlearnable_band()) return adc_quantise(measure_.uniform(params_.band_min_counts, params_.band_max_counts));
  return adc_quantise(expected_counts() + noise_sigma() * measure_.gaussian());
}

}  // namespace cbla::physics
