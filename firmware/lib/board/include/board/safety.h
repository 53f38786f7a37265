// Hard actuator limits below the engines: the engine asks, this layer
// decides what reaches the Hal. SMA wires overheat if held on (physics.md),
// and an LED at full power for hours shortens its life, so these limits hold
// whatever the learning does. Every refused or shortened command is counted.
#pragma once
#include <cstdint>

namespace board {

struct SafetyLimits {
  float sma_max_on_s = 4.0f;        // longest single activation of a wire
  float sma_min_cooldown_s = 8.0f;  // off time required before the next activation
  float sma_duty_cap = 0.4f;        // max on-fraction of a wire over the rolling window
  float sma_duty_window_s = 60.0f;  // rolling window of the duty cap
  float led_duty_cap_pct = 90.0f;   // LED duty ceiling

  // nullptr when valid, else the offending field.
  const char* validate() const;
};

struct SafetyCounters {
  uint32_t sma_on_time_clips = 0U;   // activations cut at sma_max_on_s
  uint32_t sma_cooldown_clips = 0U;  // activations refused: wire still cooling
  uint32_t sma_duty_clips = 0U;      // activations refused or cut by the rolling duty cap
  uint32_t led_clips = 0U;           // LED commands above the cap
  uint32_t total() const { return sma_on_time_clips + sma_cooldown_clips + sma_duty_clips + led_clips; }
};

// One SMA wire. update() is called with the requested state at every board
// tick; it returns the state allowed to reach the wire. A new guard (every
// boot: power-on, watchdog, fault reset) treats its wire as just switched
// off at its first update(): the wire may have been on until the reset, and
// nothing of the guard's RAM survives one, so the first activation waits a
// full cool-down too.
class SmaGuard {
 public:
  static constexpr uint8_t kBuckets = 16U;  // rolling window resolution

  bool update(bool requested, uint64_t now_us, const SafetyLimits& lim, SafetyCounters* c);
  bool on() const { return on_; }
  // On-time inside the rolling window, seconds (for tests and heartbeat).
  float window_on_s() const;

 private:
  void account(uint64_t now_us, const SafetyLimits& lim);

  bool on_ = false;
  bool ever_off_ = false;  // set at the first update(): off since then
  bool blocked_ = false;   // the current request was refused or cut: wait for it to drop
  uint64_t on_since_us_ = 0U;
  uint64_t off_since_us_ = 0U;
  uint64_t last_us_ = 0U;
  bool started_ = false;
  uint32_t bucket_on_us_[kBuckets] = {};
  uint64_t bucket_index_ = 0U;  // absolute bucket number of the newest bucket
};

// LED: clamps to [0, cap]; counts commands above the cap.
float limit_led(float requested_pct, const SafetyLimits& lim, SafetyCounters* c);

}  // namespace board
