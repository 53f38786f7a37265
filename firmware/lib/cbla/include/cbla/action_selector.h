// Adaptive ε-greedy action selection (paper §III-B.2).
//
// ε falls linearly from epsilon_max to epsilon_min as the best action value
// rises from epsilon_value_low to epsilon_value_high: when nothing promises
// learning progress, explore more. Ties for the best value are broken
// uniformly at random, so an untrained engine does not favour the first
// candidate.
#pragma once
#include <cstdint>

#include "cbla/params.h"
#include "cbla/prng.h"

namespace cbla {

enum class Policy : uint8_t { kCbla = 0, kRandom = 1 };

struct Selection {
  uint16_t index = 0;       // chosen candidate
  uint16_t best_index = 0;  // candidate with the highest value
  float best_value = 0.0f;
  float epsilon = 0.0f;
  bool explored = false;  // chosen at random
};

class ActionSelector {
 public:
  static float epsilon(const EngineParams& p, float best_value);
  // values: one per candidate (n ≥ 1).
  static Selection select(const EngineParams& p, const float* values, uint16_t n, Policy policy, Prng& prng);
};

}  // namespace cbla
