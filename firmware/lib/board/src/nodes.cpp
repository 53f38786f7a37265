#include "board/nodes.h"

namespace board {

ProtocellNode::ProtocellNode() {
  spec_.n_s = 3U;
  spec_.n_m = 1U;
  spec_.s[0] = cbla::VarSpec{"ambient_light", 0.0f, 4095.0f};
  spec_.s[1] = cbla::VarSpec{"ir", 0.0f, 4095.0f};
  spec_.s[2] = cbla::VarSpec{"ir_neighbours", 0.0f, 4095.0f};
  spec_.m[0] = cbla::VarSpec{"led_duty", 0.0f, 100.0f};
}

uint16_t ProtocellNode::possible_actions(const float*, float* out, uint16_t max_candidates) {
  if (!(span_ > 0.0f)) return cbla::grid_candidates(0.0f, max_duty_, kCandidates, out, max_candidates);
  const float lo = requested_ - span_ < 0.0f ? 0.0f : requested_ - span_;
  const float hi = requested_ + span_ > max_duty_ ? max_duty_ : requested_ + span_;
  return cbla::grid_candidates(lo, hi, kCandidates, out, max_candidates);
}

void ProtocellNode::set_inputs(uint8_t n, bool neighbours_activity) {
  physical_ = n < 1U ? 1U : (n > kMaxInputs ? kMaxInputs : n);
  has_activity_ = neighbours_activity;
  static const cbla::VarSpec kPhysical[kMaxInputs] = {
      {"ambient_light", 0.0f, 4095.0f}, {"ir", 0.0f, 4095.0f}, {"ir_neighbours", 0.0f, 4095.0f}};
  for (uint8_t i = 0U; i < physical_; ++i) spec_.s[i] = kPhysical[i];
  if (has_activity_) spec_.s[physical_] = cbla::VarSpec{"neighbours_activity", 0.0f, kVirtualInputFullScale};
  spec_.n_s = static_cast<uint8_t>(physical_ + (has_activity_ ? 1U : 0U));
  static_assert(kMaxAllInputs <= cbla::kMaxSensors, "Protocell inputs fit the engine");
}

void ProtocellNode::report(float* s) {
  for (uint8_t i = 0U; i < physical_ && i < kMaxInputs; ++i) s[i] = s_[i];
  if (has_activity_) s[physical_] = activity_;
}

void ProtocellNode::set_state(float ambient, float ir, float ir_neighbours) {
  s_[0] = ambient;
  s_[1] = ir;
  s_[2] = ir_neighbours;
}

TentacleNode::TentacleNode() {
  spec_.n_s = 5U;
  spec_.n_m = 1U;
  spec_.s[0] = cbla::VarSpec{"accel_x", -512.0f, 511.0f};
  spec_.s[1] = cbla::VarSpec{"accel_y", -512.0f, 511.0f};
  spec_.s[2] = cbla::VarSpec{"accel_z", -512.0f, 511.0f};
  spec_.s[3] = cbla::VarSpec{"ir", 0.0f, 4095.0f};
  spec_.s[4] = cbla::VarSpec{"ir_neighbours", 0.0f, 4095.0f};
  spec_.m[0] = cbla::VarSpec{"motion", 0.0f, 3.0f};
}

uint16_t TentacleNode::possible_actions(const float*, float* out, uint16_t max_candidates) {
  return cbla::grid_candidates(0.0f, 3.0f, 4U, out, max_candidates);
}

void TentacleNode::actuate(const float* m) {
  // Round to the nearest motion; anything out of range is rest.
  const float v = m[0];
  if (!(v >= 0.0f) || v > 3.5f) {
    motion_ = 0U;
    return;
  }
  motion_ = static_cast<uint8_t>(v + 0.5f);
  if (motion_ > 3U) motion_ = 0U;
}

void TentacleNode::set_inputs(uint8_t n, bool cluster_activity) {
  physical_ = n < 4U ? 4U : (n > kMaxInputs ? kMaxInputs : n);
  has_activity_ = cluster_activity;
  spec_.s[4] = cbla::VarSpec{"ir_neighbours", 0.0f, 4095.0f};
  if (has_activity_) spec_.s[physical_] = cbla::VarSpec{"cluster_activity", 0.0f, kVirtualInputFullScale};
  spec_.n_s = static_cast<uint8_t>(physical_ + (has_activity_ ? 1U : 0U));
  static_assert(kMaxAllInputs <= cbla::kMaxSensors, "Tentacle inputs fit the engine");
}

void TentacleNode::report(float* s) {
  for (uint8_t i = 0U; i < physical_ && i < kMaxInputs; ++i) s[i] = s_[i];
  if (has_activity_) s[physical_] = activity_;
}

void TentacleNode::set_state(const float* s5) {
  for (uint8_t i = 0U; i < 5U; ++i) s_[i] = s5[i];
}

}  // namespace board
