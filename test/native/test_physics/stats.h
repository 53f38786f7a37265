// Small statistics helpers shared by the physics tests.
#pragma once
#include <cmath>
#include <vector>

namespace physics_test {

struct Stats {
  float mean = 0.0f;
  float std = 0.0f;
  float min = 0.0f;
  float max = 0.0f;
};

template <typename T>
Stats stats_of(const std::vector<T>& v) {
  Stats s;
  if (v.empty()) return s;
  float sum = 0.0f;
  s.min = s.max = static_cast<float>(v.front());
  for (const T& x : v) {
    const float f = static_cast<float>(x);
    sum += f;
    s.min = std::fmin(s.min, f);
    s.max = std::fmax(s.max, f);
  }
  s.mean = sum / static_cast<float>(v.size());
  float ss = 0.0f;
  for (const T& x : v) {
    const float d = static_cast<float>(x) - s.mean;
    ss += d * d;
  }
  s.std = std::sqrt(ss / static_cast<float>(v.size()));
  return s;
}

}  // namespace physics_test
