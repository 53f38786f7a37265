#include "physics/ir_model.h"

#include <stdexcept>

namespace cbla::physics {

const char* IrParams::validate() const {
  if (const char* err = cone().validate()) return err;
  if (!finite(baseline_counts) || baseline_counts < 0.0f || baseline_counts > 4095.0f)
    return "ir baseline_counts must be in [0, 4095]";
  if (!finite(peak_counts) || peak_counts < baseline_counts || peak_counts > 4095.0f)
    return "ir peak_counts must be in [baseline_counts, 4095]";
  if (!finite(near_m) || near_m <= 0.0f || near_m >= range_m) return "ir near_m must be in (0, range_m)";
  if (!finite(noise_counts) || noise_counts < 0.0f) return "ir noise_counts must be >= 0";
  if (!finite(measure_period_s) || measure_period_s < 0.0f || measure_period_s > 1.0f)
    return "ir measure_period_s must be in [0, 1]";
  return nullptr;
}

IrModel::IrModel(const IrParams& params, uint64_t seed) : params_(params), measure_(seed, kMeasureStream) {
  if (const char* err = params_.validate()) throw std::invalid_argument(err);
  level_ = params_.baseline_counts;
  // The part's measurement clock runs free of the board's: its phase is the
  // seed's, from the process stream (the noise stream stays as it was).
  Prng phase(seed, kProcessStream);
  since_measure_s_ = phase.uniform() * params_.measure_period_s;
}

void IrModel::set_disturbance_counts(float counts) { disturbance_ = finite(counts) ? counts : 0.0f; }

float IrModel::occupant_counts(float distance_m) const {
  if (!(distance_m <= params_.range_m)) return 0.0f;  // also kNoOccupant and NaN
  const float rise = params_.peak_counts - params_.baseline_counts;
  if (distance_m <= params_.near_m) return rise;
  // Inverse-distance (the Sharp output is roughly linear in 1/d), shifted so
  // it reaches exactly 0 at the edge of the range: no jump when a body
  // crosses it.
  const float inv_far = 1.0f / params_.range_m;
  return rise * (1.0f / distance_m - inv_far) / (1.0f / params_.near_m - inv_far);
}

void IrModel::update(float t_s, float dt_s, const Occupants* room) {
  distance_m_ = room != nullptr ? room->nearest_in_view(params_.cone(), t_s) : kNoOccupant;
  const float target = params_.baseline_counts + occupant_counts(distance_m_) + disturbance_;
  if (!finite(dt_s) || dt_s <= 0.0f) return;
  const float period = params_.measure_period_s;
  if (period <= 0.0f) {
    level_ = target;
    return;
  }
  // Elapsed time, not t_s, keeps the clock exact on long runs (t_s is float).
  since_measure_s_ += dt_s;
  if (since_measure_s_ >= period) {
    since_measure_s_ = std::fmod(since_measure_s_, period);
    level_ = target;  // the measurement made within this step (the simulator's tick resolves its time)
  }
}

uint16_t IrModel::read_counts() { return adc_quantise(level_ + params_.noise_counts * measure_.gaussian()); }

}  // namespace cbla::physics
