#include "physics/tentacle_model.h"

#include <algorithm>
#include <stdexcept>

namespace cbla::physics {

const char* TentacleParams::validate() const {
  if (!finite(ambient_c) || ambient_c < -40.0f || ambient_c > 60.0f)
    return "tentacle ambient_c must be in [-40, 60] degC";
  if (!finite(thermal_tau_s) || thermal_tau_s <= 0.0f) return "tentacle thermal_tau_s must be > 0";
  if (!finite(full_drive_rise_c) || full_drive_rise_c <= 0.0f) return "tentacle full_drive_rise_c must be > 0";
  if (!finite(transform_start_c) || !finite(transform_finish_c) || transform_finish_c <= transform_start_c)
    return "tentacle transform_finish_c must be above transform_start_c";
  if (transform_start_c <= ambient_c) return "tentacle transform_start_c must be above ambient_c";
  if (!finite(rest_lowering_deg) || std::fabs(rest_lowering_deg) > 90.0f)
    return "tentacle rest_lowering_deg must be in [-90, 90]";
  if (!finite(lateral_gain_deg) || std::fabs(lateral_gain_deg) > 90.0f)
    return "tentacle lateral_gain_deg must be in [-90, 90]";
  if (!finite(lowering_gain_deg) || std::fabs(lowering_gain_deg) > 90.0f)
    return "tentacle lowering_gain_deg must be in [-90, 90]";
  if (!finite(natural_freq_hz) || natural_freq_hz <= 0.0f || natural_freq_hz > 20.0f)
    return "tentacle natural_freq_hz must be in (0, 20]";
  if (!finite(damping_ratio) || damping_ratio < 0.0f || damping_ratio > 10.0f)
    return "tentacle damping_ratio must be in [0, 10]";
  if (!finite(sensor_arm_m) || sensor_arm_m < 0.0f) return "tentacle sensor_arm_m must be >= 0";
  if (!finite(accel_noise_counts) || accel_noise_counts < 0.0f) return "tentacle accel_noise_counts must be >= 0";
  if (!finite(ir_counts_per_deg) || !finite(ir_counts_per_deg_s)) return "tentacle IR disturbance gains must be finite";
  // Semi-implicit Euler on the frond needs w*h well below 2; keep it below 0.2.
  if (!finite(max_substep_s) || max_substep_s <= 0.0f || 2.0f * kPi * natural_freq_hz * max_substep_s > 0.2f)
    return "tentacle max_substep_s must be > 0 and below 0.2 / (2 pi natural_freq_hz)";
  return nullptr;
}

TentacleModel::TentacleModel(const TentacleParams& params, uint64_t seed)
    : params_(params), measure_(seed, kMeasureStream) {
  if (const char* err = params_.validate()) throw std::invalid_argument(err);
  temp_c_[0] = temp_c_[1] = params_.ambient_c;
  low_ = deg_to_rad(params_.rest_lowering_deg);
}

void TentacleModel::set_drive(float left_duty, float right_duty) {
  drive_[0] = std::isnan(left_duty) ? 0.0f : clampf(left_duty, 0.0f, 1.0f);
  drive_[1] = std::isnan(right_duty) ? 0.0f : clampf(right_duty, 0.0f, 1.0f);
}

void TentacleModel::set_action(TentacleAction action) {
  switch (action) {
    case TentacleAction::kLeft: set_drive(1.0f, 0.0f); break;
    case TentacleAction::kRight: set_drive(0.0f, 1.0f); break;
    case TentacleAction::kCentre: set_drive(1.0f, 1.0f); break;
    case TentacleAction::kRest:
    default: set_drive(0.0f, 0.0f); break;
  }
}

float TentacleModel::contraction(SmaWire w) const {
  const float span = params_.transform_finish_c - params_.transform_start_c;
  return smoothstep01((temp_c_[index(w)] - params_.transform_start_c) / span);
}

void TentacleModel::substep(float h) {
  // Thermal: exact step of the linear first-order ODE with constant drive.
  const float decay = std::exp(-h / params_.thermal_tau_s);
  for (std::size_t i = 0; i < 2U; ++i) {
    const float steady = params_.ambient_c + drive_[i] * params_.full_drive_rise_c;
    temp_c_[i] = steady + (temp_c_[i] - steady) * decay;
  }
  const float cl = contraction(SmaWire::kLeft);
  const float cr = contraction(SmaWire::kRight);
  const float lat_target = deg_to_rad(params_.lateral_gain_deg * (cl - cr));
  const float low_target = deg_to_rad(params_.rest_lowering_deg + params_.lowering_gain_deg * 0.5f * (cl + cr));

  // Mechanics: semi-implicit (symplectic) Euler, stable for w*h < 2.
  const float w = 2.0f * kPi * params_.natural_freq_hz;
  const float k = w * w;
  const float c = 2.0f * params_.damping_ratio * w;
  lat_a_ = k * (lat_target - lat_) - c * lat_v_;
  low_a_ = k * (low_target - low_) - c * low_v_;
  lat_v_ += h * lat_a_;
  low_v_ += h * low_a_;
  lat_ += h * lat_v_;
  low_ += h * low_v_;
}

void TentacleModel::update(float /*t_s*/, float dt_s) {
  if (!finite(dt_s) || dt_s <= 0.0f) return;
  const float n = std::ceil(dt_s / params_.max_substep_s);
  const auto steps = static_cast<uint32_t>(n);
  const float h = dt_s / n;
  for (uint32_t i = 0; i < steps; ++i) substep(h);
}

AccelMean TentacleModel::expected_accel_counts() const {
  // Gravity ("up") in the frond frame after rotating by the lowering angle
  // about x then the lateral angle about y, plus the tangential acceleration
  // of the sensor on its arm (hanging below the pivot along -z).
  const float arm_g = params_.sensor_arm_m / kStandardGravity;
  const float fx = -std::sin(lat_) * std::cos(low_) - arm_g * lat_a_;
  const float fy = std::sin(low_) + arm_g * low_a_;
  const float fz = std::cos(lat_) * std::cos(low_);
  return AccelMean{fx * kAdxl345LsbPerG, fy * kAdxl345LsbPerG, fz * kAdxl345LsbPerG};
}

namespace {
int16_t accel_quantise(float counts) {
  const float lo = static_cast<float>(kAdxl345Min);
  const float hi = static_cast<float>(kAdxl345Max);
  if (std::isnan(counts)) return 0;
  return static_cast<int16_t>(std::lround(clampf(counts, lo, hi)));
}
}  // namespace

AccelCounts TentacleModel::read_accel() {
  const AccelMean e = expected_accel_counts();
  const float s = params_.accel_noise_counts;
  AccelCounts out;
  out.x = accel_quantise(e.x + s * measure_.gaussian());
  out.y = accel_quantise(e.y + s * measure_.gaussian());
  out.z = accel_quantise(e.z + s * measure_.gaussian());
  return out;
}

float TentacleModel::ir_disturbance_counts() const {
  const float dlat = rad_to_deg(lat_);
  const float dlow = rad_to_deg(low_) - params_.rest_lowering_deg;
  const float vlat = rad_to_deg(lat_v_);
  const float vlow = rad_to_deg(low_v_);
  return params_.ir_counts_per_deg * std::sqrt(dlat * dlat + dlow * dlow) +
         params_.ir_counts_per_deg_s * std::sqrt(vlat * vlat + vlow * vlow);
}

void AccelAverager::add(const AccelCounts& s) {
  ++n_;
  sx_ += static_cast<float>(s.x);
  sy_ += static_cast<float>(s.y);
  sz_ += static_cast<float>(s.z);
}

AccelMean AccelAverager::mean() const {
  if (n_ == 0U) return AccelMean{};
  const float inv = 1.0f / static_cast<float>(n_);
  return AccelMean{sx_ * inv, sy_ * inv, sz_ * inv};
}

AccelMean sample_mean(TentacleModel& model, float t0_s, float duration_s, float sample_dt_s) {
  AccelAverager avg;
  if (!(sample_dt_s > 0.0f) || !(duration_s > 0.0f)) return avg.mean();
  const long n = std::max(1L, std::lround(duration_s / sample_dt_s));
  for (long i = 1; i <= n; ++i) {
    model.update(t0_s + static_cast<float>(i) * sample_dt_s, sample_dt_s);
    avg.add(model.read_accel());
  }
  return avg.mean();
}

}  // namespace cbla::physics
