#include "cbla/kga.h"

#include <cmath>

#include "cbla/exact_divide.h"

namespace cbla {

uint16_t Kga::to_fixed(float v) {
  if (!(v > 0.0f)) return 0U;  // also maps NaN to 0
  const float q = std::nearbyint(v * kFixedScale);
  return q >= 65535.0f ? static_cast<uint16_t>(65535U) : static_cast<uint16_t>(q);
}

float Kga::rms(const float* actual, const float* predicted, uint8_t n) {
  if (n == 0U) return 0.0f;
  float sum = 0.0f;
  for (uint8_t i = 0; i < n; ++i) {
    const float d = actual[i] - predicted[i];
    sum += d * d;
  }
  return std::sqrt(exact_divide(sum, static_cast<float>(n)));
}

uint8_t Kga::pack_error(uint16_t v) {
  if (v < 32U) return static_cast<uint8_t>(v);
  uint8_t bits = 0;
  for (uint16_t x = v; x != 0U; x = static_cast<uint16_t>(x >> 1U)) ++bits;  // 6..16
  const uint16_t mantissa = static_cast<uint16_t>(v >> (bits - 5U));         // 16..31
  return static_cast<uint8_t>(32U + (bits - 6U) * 16U + (mantissa - 16U));   // ≤ 207
}

uint16_t Kga::unpack_error(uint8_t q) {
  if (q < 32U) return q;
  const uint8_t bits = static_cast<uint8_t>((q - 32U) / 16U + 6U);
  if (bits > 16U) return 65535U;  // not produced by pack_error
  const uint32_t mantissa = (q - 32U) % 16U + 16U;
  // The middle of the packed step.
  const uint32_t v = (mantissa << (bits - 5U)) + (1UL << (bits - 6U));
  return v > 65535U ? static_cast<uint16_t>(65535U) : static_cast<uint16_t>(v);
}

namespace {
// Entries a mean sums at most (the window is a uint8_t) times the largest
// entry stays below 2^24, the float mantissa's exact-integer range.
constexpr uint32_t kMaxErrorsSummed = 255U;
static_assert(kMaxErrorsSummed * 65535U < (1UL << 24U), "an integer sum of errors must convert to float exactly");
}  // namespace

float Kga::update(KgaState& st, uint16_t* ring, float error, uint8_t window, uint8_t delay) const {
  if (window_cap_ == 0U || delay_cap_ == 0U) return 0.0f;
  if (window < 1U) window = 1U;
  if (window > window_cap_) window = window_cap_;
  if (delay < 1U) delay = 1U;
  if (delay > delay_cap_) delay = delay_cap_;
  uint16_t* errors = ring;               // window_cap_ entries
  uint16_t* means = ring + window_cap_;  // delay_cap_ + 1 entries
  const uint8_t mean_cap = static_cast<uint8_t>(delay_cap_ + 1U);

  if (st.error_head >= window_cap_) st.error_head = 0;  // defensive: corrupt state
  errors[st.error_head] = to_fixed(error);
  st.error_head = static_cast<uint8_t>((st.error_head + 1U) % window_cap_);
  if (st.errors < window_cap_) ++st.errors;

  const uint8_t n = st.errors < window ? st.errors : window;
  // The errors are whole 1/16 steps, so their sum in integers is exact and,
  // below 2^24 steps, so is the float sum the mean once was (each partial sum
  // of at most kMaxErrorsSummed entries of < 2^16 steps fits a float's
  // mantissa): the same mean, without a soft-float addition per entry.
  uint32_t sum = 0U;
  uint8_t at = st.error_head;
  for (uint8_t k = 0; k < n; ++k) {
    at = at == 0U ? static_cast<uint8_t>(window_cap_ - 1U) : static_cast<uint8_t>(at - 1U);
    sum += errors[at];
  }
  st.mean_error = exact_divide(from_fixed(sum), static_cast<float>(n));

  // metaM: the mean recorded `delay` appends ago (ring holds past means, newest last).
  float meta = st.mean_error;
  if (st.means > 0U) {
    const uint8_t back = st.means < delay ? st.means : delay;
    const uint8_t idx = static_cast<uint8_t>((st.mean_head + mean_cap - back) % mean_cap);
    meta = from_fixed(means[idx]);
  }
  if (st.mean_head >= mean_cap) st.mean_head = 0;
  means[st.mean_head] = to_fixed(st.mean_error);
  st.mean_head = static_cast<uint8_t>((st.mean_head + 1U) % mean_cap);
  if (st.means < mean_cap) ++st.means;

  st.reward = meta - st.mean_error;
  return st.reward;
}

}  // namespace cbla
