// IR proximity sensor (Sharp GP2Y0A02-style analog output, read by a 12-bit ADC).
//
// level = baseline_counts + occupant(d) + frond disturbance, as the part last
// measured it: it measures on its own clock every measure_period_s and holds
// each result until the next (its datasheet's timing chart);
// reading = level + N(0, noise_counts), rounded and clamped to 0..4095.
//   occupant(d) = (peak_counts - baseline_counts) * (1/d - 1/R) / (1/near_m - 1/R)
// for near_m <= d <= R (R = range_m), the full rise below near_m, 0 beyond R
// or when no body overlaps the field of view. d is the distance to the
// nearest body surface inside the cone (Occupants::nearest_in_view).
#pragma once
#include <cstdint>

#include "physics/common.h"
#include "physics/occupants.h"

namespace cbla::physics {

struct IrParams {
  float x_m = 0.0f;  // sensor position in the room
  float y_m = 0.0f;
  float facing_deg = 0.0f;       // 0 = +x, 90 = +y
  float half_angle_deg = 15.0f;  // deg, half-width of the sector in which a body counts
  float range_m = 1.5f;          // m, nothing beyond this is seen

  // The GP2Y0A02YK0F's two specified typical points (3.3 V ADC reference):
  // 0.40 V with the object at 150 cm, 2.05 V more at 20 cm (docs/physics.md).
  float baseline_counts = 496.0f;    // counts, nothing nearer than range_m (its 150 cm value)
  float peak_counts = 3040.0f;       // counts, body at or closer than near_m (its 20 cm value)
  float near_m = 0.20f;              // m, the start of its measuring range; held below it
  float noise_counts = 4.0f;         // counts rms
  float measure_period_s = 0.0383f;  // s, one measurement every 38.3 ms, held; 0 = continuous

  const char* validate() const;
  ViewCone cone() const { return ViewCone{x_m, y_m, facing_deg, half_angle_deg, range_m}; }
};

class IrModel {
 public:
  explicit IrModel(const IrParams& params = IrParams{}, uint64_t seed = 1U);

  // Counts added by fronds moving near the sensor (sum of the cluster's
  // TentacleModel::ir_disturbance_counts()); held until changed.
  void set_disturbance_counts(float counts);

  void update(float t_s, float dt_s, const Occupants* room = nullptr);

  uint16_t read_counts();  // one conversion, fresh noise each call

  float occupant_counts(float distance_m) const;             // noise-free curve; 0 for kNoOccupant
  float occupant_distance_m() const { return distance_m_; }  // last update; kNoOccupant if none
  float expected_counts() const { return level_; }           // held noise-free level
  const IrParams& params() const { return params_; }

 private:
  IrParams params_;
  Prng measure_;
  float disturbance_ = 0.0f;
  float distance_m_ = kNoOccupant;
  float level_ = 0.0f;
  float since_measure_s_ = 0.0f;  // time since the held measurement; its start is the part's own phase
};

}  // namespace cbla::physics
