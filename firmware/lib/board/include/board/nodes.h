// Node adapters (cbla::Node) for the two node types of a cluster. They hold
// the node's variable specs, propose candidate actions, name the idle action
// and keep the latest sensed state; actuation goes through the Board, which
// applies the safety limits before anything reaches the Hal.
#pragma once
#include <cstdint>

#include "cbla/node.h"

namespace board {

// Virtual inputs (docs/engine.md, "Virtual inputs") are on the same full
// scale as the 12-bit ADC counts they sit beside: 0..4095.
constexpr float kVirtualInputFullScale = 4095.0f;

// S = [ambient_light, ir, ir_neighbours] (12-bit counts), M = [LED duty 0..100];
// with virtual inputs on a board with neighbours, + neighbours_activity.
class ProtocellNode final : public cbla::Node {
 public:
  static constexpr uint16_t kCandidates = 100U;  // evenly spaced over 0..duty limit
  ProtocellNode();
  const cbla::NodeSpec& spec() const override { return spec_; }
  uint16_t possible_actions(const float* s, float* out, uint16_t max_candidates) override;
  void idle_action(float* m) const override { m[0] = 0.0f; }  // LED off
  void actuate(const float* m) override { requested_ = m[0]; }
  void report(float* s) override;
  void set_state(float ambient, float ir, float ir_neighbours);
  float requested() const { return requested_; }
  // 0: candidates span the whole 0..100 range; > 0: they span last M ± span
  // (the 2015 code's "around the last M": the LED wanders instead of jumping).
  void set_candidate_span(float span) { span_ = span; }
  // Candidates never exceed the LED's safety cap: the engine is offered only
  // actions the board will apply as asked.
  void set_duty_limit(float max_pct) { max_duty_ = max_pct > 100.0f ? 100.0f : (max_pct > 0.0f ? max_pct : 0.0f); }
  static constexpr uint8_t kMaxInputs = 3U;  // physical inputs
  static constexpr uint8_t kMaxAllInputs = kMaxInputs + 1U;
  // Uses the first n of [ambient_light, ir, ir_neighbours] as S (1..3), then
  // neighbours_activity when `neighbours_activity` (a virtual input).
  void set_inputs(uint8_t n, bool neighbours_activity);
  void set_neighbours_activity(float v) { activity_ = v; }
  bool has_neighbours_activity() const { return has_activity_; }

 private:
  cbla::NodeSpec spec_;
  float s_[kMaxInputs] = {};
  uint8_t physical_ = kMaxInputs;
  bool has_activity_ = false;
  float activity_ = 0.0f;
  float requested_ = 0.0f;
  float span_ = 0.0f;
  float max_duty_ = 100.0f;
};

// S = [accel x, y, z mean over the period (counts), ir mean, ir_neighbours mean]
// (the last only on a board with neighbours), then cluster_activity with
// virtual inputs on; M = [motion 0..3: rest, left, right, centre].
class TentacleNode final : public cbla::Node {
 public:
  TentacleNode();
  const cbla::NodeSpec& spec() const override { return spec_; }
  uint16_t possible_actions(const float* s, float* out, uint16_t max_candidates) override;
  void idle_action(float* m) const override { m[0] = 0.0f; }  // rest: no current through the wires
  void actuate(const float* m) override;
  void report(float* s) override;
  void set_state(const float* s5);
  uint8_t motion() const { return motion_; }
  static constexpr uint8_t kMaxInputs = 5U;  // physical inputs
  static constexpr uint8_t kMaxAllInputs = kMaxInputs + 1U;
  // 4: [accel x, y, z, ir] (the paper's inputs); 5: + ir_neighbours; then
  // cluster_activity when `cluster_activity` (a virtual input).
  void set_inputs(uint8_t n, bool cluster_activity);
  void set_cluster_activity(float v) { activity_ = v; }
  bool has_cluster_activity() const { return has_activity_; }

 private:
  cbla::NodeSpec spec_;
  float s_[kMaxInputs] = {};
  uint8_t physical_ = kMaxInputs;
  bool has_activity_ = false;
  float activity_ = 0.0f;
  uint8_t motion_ = 0U;
};

}  // namespace board
