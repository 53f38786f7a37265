// A small deterministic environment behind board::Hal, for tests and
// benchmarks that need a running Board without the simulator's physics:
// light follows the LED, IR drifts slowly, accelerometers see the wires.
#pragma once
#include <cmath>
#include <cstdint>

#include "board/board.h"
#include "cbla/prng.h"

namespace cbla_test {

class EnvHal final : public board::Hal {
 public:
  // `clock` lets several boards share one virtual clock; without it the
  // board's time is `t_us`.
  explicit EnvHal(uint64_t seed, const uint64_t* clock = nullptr) : prng_(seed), clock_(clock) {}
  uint64_t t_us = 0U;
  float led = 0.0f;
  bool wire[board::kTentacles][2] = {};
  uint64_t now_us() override { return clock_ != nullptr ? *clock_ : t_us; }
  uint16_t read_ambient_light() override {
    return static_cast<uint16_t>(600.0f + 25.0f * led + prng_.uniform(-10.0f, 10.0f));
  }
  uint16_t read_ir() override {
    const float t = static_cast<float>(now_us()) * 1e-6f;
    return static_cast<uint16_t>(1200.0f + 300.0f * std::sin(0.2f * t) + prng_.uniform(-20.0f, 20.0f));
  }
  void set_led_duty(float d) override { led = d; }
  void set_sma(uint8_t t, uint8_t w, bool on) override {
    if (t < board::kTentacles && w < 2U) wire[t][w] = on;
  }
  bool read_accel(uint8_t t, board::AccelCounts* a) override {
    if (t >= board::kTentacles) return false;
    a->x = static_cast<int16_t>((wire[t][0] ? 80 : 0) - (wire[t][1] ? 80 : 0) + static_cast<int>(prng_.below(5U)));
    a->y = static_cast<int16_t>(prng_.below(5U));
    a->z = 256;
    return true;
  }

 private:
  cbla::Prng prng_;
  const uint64_t* clock_ = nullptr;
};

}  // namespace cbla_test
