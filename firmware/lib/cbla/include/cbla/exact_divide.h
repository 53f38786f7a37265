// Float division, correctly rounded (IEEE 754 binary32, round to nearest
// even: the same bits as `a / b`), with the Cortex-M4's integer divider.
//
// Why: the board has no FPU, and the soft-float library's division
// (__divsf3) costs about 144 instructions; the step divides some 20 times
// (the Cholesky factor and its substitutions, the means). The quotient's
// 25 bits come from three 32-bit UDIVs of 8 bits each; the remainder gives
// the sticky bit. About 45 instructions. Anything but two normal operands
// with a normal quotient (zeros, subnormals, infinities, NaN, overflow,
// underflow) goes to `a / b` itself, so every input gives a / b's bits
// (test_engine_units: ExactSteps.DivideIsTheFloatDivision).
#pragma once
#include <cstdint>
#include <cstring>

namespace cbla {

inline float exact_divide(float a, float b) {
  uint32_t ua = 0;
  uint32_t ub = 0;
  std::memcpy(&ua, &a, sizeof(ua));
  std::memcpy(&ub, &b, sizeof(ub));
  const uint32_t ea = (ua >> 23U) & 0xFFU;
  const uint32_t eb = (ub >> 23U) & 0xFFU;
  if (ea == 0U || ea == 0xFFU || eb == 0U || eb == 0xFFU) return a / b;
  uint32_t ma = (ua & 0x7FFFFFU) | 0x800000U;  // [2^23, 2^24)
  const uint32_t mb = (ub & 0x7FFFFFU) | 0x800000U;
  int32_t e = static_cast<int32_t>(ea) - static_cast<int32_t>(eb) + 127;
  if (ma < mb) {  // the quotient's leading bit is the next one down
    ma <<= 1U;
    --e;
  }
  // ma / mb in [1, 2): one integer bit, then 8 bits per step (r < mb < 2^24,
  // so r << 8 fits 32 bits): q = floor(ma / mb · 2^24), 25 bits.
  uint32_t q = 1U;
  uint32_t r = ma - mb;
  for (int step = 0; step < 3; ++step) {
    const uint32_t shifted = r << 8U;
    const uint32_t digit = shifted / mb;
    r = shifted - digit * mb;
    q = (q << 8U) | digit;
  }
  // 24 bits of mantissa and one guard bit; the remainder is the sticky bit.
  uint32_t m = q >> 1U;
  if ((q & 1U) != 0U && (r != 0U || (m & 1U) != 0U)) ++m;
  if (m == 0x1000000U) {  // rounded up to the next power of two
    m >>= 1U;
    ++e;
  }
  if (e <= 0 || e >= 0xFF) return a / b;  // subnormal or overflowing quotient
  const uint32_t bits = ((ua ^ ub) & 0x80000000U) | (static_cast<uint32_t>(e) << 23U) | (m & 0x7FFFFFU);
  float out = 0.0f;
  std::memcpy(&out, &bits, sizeof(out));
  return out;
}

}  // namespace cbla
