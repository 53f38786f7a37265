#include "cbla/action_selector.h"

#include "cbla/exact_divide.h"
#include "cbla/float_order.h"

namespace cbla {

float ActionSelector::epsilon(const EngineParams& p, float best_value) {
  if (best_value <= p.epsilon_value_low) return p.epsilon_max;
  if (best_value >= p.epsilon_value_high) return p.epsilon_min;
  const float f = exact_divide(best_value - p.epsilon_value_low, p.epsilon_value_high - p.epsilon_value_low);
  return p.epsilon_max + f * (p.epsilon_min - p.epsilon_max);
}

Selection ActionSelector::select(const EngineParams& p, const float* values, uint16_t n, Policy policy, Prng& prng) {
  Selection s;
  if (n == 0U) return s;
  float best = values[0];
  int32_t best_key = float_order_key(best);
  uint16_t ties = 1;
  uint16_t best_index = 0;
  // Nothing compares greater than or equal to a NaN first value: it stays
  // the best, as with float compares.
  for (uint16_t i = 1; i < n && best_key != kNanOrderKey; ++i) {
    const int32_t k = float_order_key(values[i]);
    if (k == kNanOrderKey) continue;  // a NaN value is neither above nor equal to the best
    if (k > best_key) {
      best = values[i];
      best_key = k;
      best_index = i;
      ties = 1;
    } else if (k == best_key) {
      // Reservoir choice among equal values: each tie ends up equally likely.
      ++ties;
      if (prng.below(ties) == 0U) best_index = i;
    }
  }
  s.best_index = best_index;
  s.best_value = best;
  s.epsilon = policy == Policy::kRandom ? 1.0f : epsilon(p, best);
  if (prng.chance(s.epsilon)) {
    s.index = static_cast<uint16_t>(prng.below(n));
    s.explored = true;
  } else {
    s.index = best_index;
  }
  return s;
}

}  // namespace cbla
