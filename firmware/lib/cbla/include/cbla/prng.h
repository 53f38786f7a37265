// Deterministic pseudo-random numbers for the engine and the simulator.
//
// A permuted 64-bit linear congruential generator (the PCG family's
// XSH-RR output function). Small state, no tables, integer-only, so the same
// seed gives the same sequence natively and on a Cortex-M4. Never use rand():
// its sequence differs between C libraries and it has hidden global state.
#pragma once
#include <cstdint>

namespace cbla {

class Prng {
 public:
  explicit Prng(uint64_t seed = 0x853c49e6748fea9bULL, uint64_t stream = 0xda3e39cb94b95bdbULL) {
    reseed(seed, stream);
  }

  void reseed(uint64_t seed, uint64_t stream = 0xda3e39cb94b95bdbULL) {
    state_ = 0U;
    increment_ = (stream << 1U) | 1U;  // must be odd
    (void)next_u32();
    state_ += seed;
    (void)next_u32();
  }

  uint32_t next_u32() {
    const uint64_t old = state_;
    state_ = old * 6364136223846793005ULL + increment_;
    const uint32_t xorshifted = static_cast<uint32_t>(((old >> 18U) ^ old) >> 27U);
    const uint32_t rot = static_cast<uint32_t>(old >> 59U);
    return (xorshifted >> rot) | (xorshifted << ((32U - rot) & 31U));
  }

  // Uniform in [0, 1) with 24 bits of resolution (exactly representable).
  float uniform() { return static_cast<float>(next_u32() >> 8U) * (1.0f / 16777216.0f); }

  float uniform(float lo, float hi) { return lo + (hi - lo) * uniform(); }

  // Uniform integer in [0, bound), bound > 0; rejection keeps it unbiased.
  uint32_t below(uint32_t bound) {
    if (bound <= 1U) return 0U;
    for (;;) {
      const uint32_t r = next_u32();
      // The threshold is below `bound`: only a draw below `bound` needs it.
      if (r >= bound || r >= (0U - bound) % bound) return r % bound;
    }
  }

  bool chance(float probability) { return uniform() < probability; }

  // Approximately standard normal: sum of four uniforms, rescaled (Irwin-Hall).
  // No log/sqrt/cos, so it is cheap without an FPU and identical everywhere.
  float gaussian() {
    const float sum = uniform() + uniform() + uniform() + uniform();
    return (sum - 2.0f) * 1.7320508f;  // variance of the sum is 4/12
  }

 private:
  uint64_t state_ = 0U;
  uint64_t increment_ = 1U;
};

}  // namespace cbla
