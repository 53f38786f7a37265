// The node: the part of the sculpture one engine learns about (paper §III-B.1).
// A node names its sensor inputs S and actuator outputs M with their ranges,
// proposes the candidate actions for a state, actuates, and reports S(t+1).
#pragma once
#include <cstdint>

#include "cbla/limits.h"

namespace cbla {

struct VarSpec {
  const char* name;  // static string, e.g. "ambient_light"
  float lo;          // inclusive range of the variable in raw units
  float hi;
};

struct NodeSpec {
  uint8_t n_s = 0;  // sensor inputs, 1..kMaxSensors
  uint8_t n_m = 0;  // actuator outputs, 1..kMaxMotors
  VarSpec s[kMaxSensors] = {};
  VarSpec m[kMaxMotors] = {};
};

// Checks counts and ranges (lo < hi, finite). Returns nullptr or a reason.
const char* validate(const NodeSpec& spec);

class Node {
 public:
  virtual const NodeSpec& spec() const = 0;
  // Writes up to `max_candidates` actions (each spec().n_m values, row after
  // row) for state `s`; returns how many. Must return at least one.
  virtual uint16_t possible_actions(const float* s, float* out, uint16_t max_candidates) = 0;
  // The least-power action, used in idle mode.
  virtual void idle_action(float* m) const = 0;
  virtual void actuate(const float* m) = 0;
  // The resulting sensor state S(t+1), spec().n_s values.
  virtual void report(float* s) = 0;

 protected:
  ~Node() = default;
};

// Evenly spaced one-dimensional candidates in [lo, hi] (n >= 1; n == 1 gives lo).
uint16_t grid_candidates(float lo, float hi, uint16_t n, float* out, uint16_t max_candidates);

}  // namespace cbla
