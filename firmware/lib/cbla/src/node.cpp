#include "cbla/node.h"

#include <cmath>

namespace cbla {

namespace {
bool range_ok(const VarSpec& v) { return std::isfinite(v.lo) && std::isfinite(v.hi) && v.lo < v.hi; }
}  // namespace

const char* validate(const NodeSpec& spec) {
  if (spec.n_s < 1U || spec.n_s > kMaxSensors) return "sensor count out of range";
  if (spec.n_m < 1U || spec.n_m > kMaxMotors) return "actuator count out of range";
  for (uint8_t i = 0; i < spec.n_s; ++i) {
    if (!range_ok(spec.s[i])) return "sensor range must be finite with lo < hi";
  }
  for (uint8_t i = 0; i < spec.n_m; ++i) {
    if (!range_ok(spec.m[i])) return "actuator range must be finite with lo < hi";
  }
  return nullptr;
}

uint16_t grid_candidates(float lo, float hi, uint16_t n, float* out, uint16_t max_candidates) {
  if (n > max_candidates) n = max_candidates;
  if (n == 0U) return 0U;
  if (n == 1U) {
    out[0] = lo;
    return 1U;
  }
  const float step = (hi - lo) / static_cast<float>(n - 1U);
  for (uint16_t i = 0; i < n; ++i) out[i] = lo + step * static_cast<float>(i);
  out[n - 1U] = hi;  // exact end point despite rounding
  return n;
}

}  // namespace cbla
