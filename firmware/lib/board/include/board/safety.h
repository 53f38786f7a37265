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

// The SMA limits in whole microseconds, converted once when the limits are
// set (SmaLimitsUs::from), so the guard's per-tick path on the FPU-less
// Cortex-M4 is integer compares and additions only: no float arithmetic, no
// float -> 64-bit conversion and no 64-bit division per tick.
struct SmaLimitsUs {
  // 32 bits hold every validated limit (at most 600 s, a 225 s bucket, a
  // 1 800 s budget); the board's RAM has no room for more.
  uint32_t max_on_us = 0U;            // an activation this long is cut
  uint32_t cooldown_us = UINT32_MAX;  // off this long before the next activation
  uint32_t bucket_us = 1000000U;      // one of SmaGuard::kBuckets slices of the duty window
  // The smallest on-time in the window (µs) that is at the duty cap: exactly
  // where the float rule "on_s >= sma_duty_cap * sma_duty_window_s" starts to
  // hold, so the integer compare refuses at the same microsecond.
  uint32_t duty_budget_us = 0U;

  // Limits that validate() refuses convert to "never on" (the default
  // members: no on-time allowed, no duty budget); a board never holds such.
  static SmaLimitsUs from(const SafetyLimits& lim);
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
  static_assert((kBuckets & (kBuckets - 1U)) == 0U, "the bucket ring wraps with a mask");

  // The board's path: limits converted once (Board keeps them with its config).
  bool update(bool requested, uint64_t now_us, const SmaLimitsUs& lim, SafetyCounters* c);
  // Converts `lim` at every call (tests and tools; the same decisions).
  bool update(bool requested, uint64_t now_us, const SafetyLimits& lim, SafetyCounters* c) {
    return update(requested, now_us, SmaLimitsUs::from(lim), c);
  }
  bool on() const { return on_; }
  // On-time inside the rolling window, seconds (for tests and heartbeat).
  float window_on_s() const { return static_cast<float>(window_on_us()) * 1.0e-6f; }
  // The same in µs: summed when asked (only while a request is live), which
  // keeps a guard as small as before (RAM: 6 guards per board).
  uint64_t window_on_us() const;

 private:
  void account(uint64_t now_us, const SmaLimitsUs& lim);
  void next_bucket();

  bool on_ = false;
  bool ever_off_ = false;  // set at the first update(): off since then
  bool blocked_ = false;   // the current request was refused or cut: wait for it to drop
  uint8_t newest_ = 0U;    // ring slot of the newest bucket
  // The width the ring was laid out with; 0 until the first update(). (The
  // four bytes above and this fill the 8 before the times: 104 B a guard.)
  uint32_t bucket_us_ = 0U;
  uint64_t on_since_us_ = 0U;
  uint64_t off_since_us_ = 0U;
  uint64_t last_us_ = 0U;
  // The newest bucket ends here (an absolute multiple of bucket_us_, as when
  // the bucket was the time divided by the width); last_us_ <= newest_end_us_.
  uint64_t newest_end_us_ = 0U;
  uint32_t bucket_on_us_[kBuckets] = {};
};

// LED: clamps to [0, cap]; counts commands above the cap.
float limit_led(float requested_pct, const SafetyLimits& lim, SafetyCounters* c);

}  // namespace board
