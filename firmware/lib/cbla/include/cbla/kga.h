// Knowledge gain assessor of one region (paper Fig. 4).
//
//   e(t+1)  = RMS(S(t+1) − S'(t+1))
//   <e>     = mean of the region's last δ errors
//   metaM   = <e> as it was τ appends earlier (the oldest known while the
//             region is younger than τ appends)
//   reward  = metaM − <e>
//
// Errors and past means live in caller-owned uint16 rings (1/16 unit fixed
// point, saturating at 4095.94), so a region costs 2·(δmax + τmax + 1) bytes.
#pragma once
#include <cstdint>

namespace cbla {

struct KgaState {
  uint8_t errors = 0;      // valid entries in the error ring
  uint8_t error_head = 0;  // next write position
  uint8_t means = 0;       // valid entries in the mean history ring
  uint8_t mean_head = 0;
  float mean_error = 0.0f;
  float reward = 0.0f;
};

class Kga {
 public:
  static constexpr float kFixedScale = 16.0f;
  // An error as the rings keep it: 1/16 count steps, saturating, NaN as 0.
  static uint16_t to_fixed(float error);
  // Also a sum of steps: exact while below 2^24 (a float's integer range).
  static float from_fixed(uint32_t q) { return static_cast<float>(q) * (1.0f / kFixedScale); }
  // A fixed-point error in one byte, for the per-exemplar errors a split
  // replays: exact below 2 counts (32 steps of 1/16), then 16 steps per
  // octave, so at most 3.1 % off; saturates at 65535. Integer arithmetic
  // only, so the board and the native build agree bit for bit.
  static uint8_t pack_error(uint16_t fixed);
  static uint16_t unpack_error(uint8_t packed);
  static constexpr uint16_t ring_size(uint8_t window_capacity, uint8_t delay_capacity) {
    return static_cast<uint16_t>(window_capacity + delay_capacity + 1U);
  }

  Kga() = default;
  Kga(uint8_t window_capacity, uint8_t delay_capacity) : window_cap_(window_capacity), delay_cap_(delay_capacity) {}

  // Adds one error to the region (`ring` has ring_size() entries) and returns
  // the reward; window ≤ window capacity, delay ≤ delay capacity.
  float update(KgaState& st, uint16_t* ring, float error, uint8_t window, uint8_t delay) const;
  static float rms(const float* actual, const float* predicted, uint8_t n);

 private:
  uint8_t window_cap_ = 0;
  uint8_t delay_cap_ = 0;
};

}  // namespace cbla
