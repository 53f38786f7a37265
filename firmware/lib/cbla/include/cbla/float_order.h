// A float's order as an integer's: sign and magnitude to a signed integer,
// so `a < b`, `a > b` and `a == b` of two non-NaN floats are exactly the same
// comparisons of their keys (−0 and +0 share the key 0). A handful of integer
// instructions instead of a soft-float compare (~25 instructions on the
// FPU-less board). NaN gets kNanOrderKey, above every number.
#pragma once
#include <cstdint>
#include <cstring>

namespace cbla {

constexpr int32_t kNanOrderKey = INT32_MAX;

inline int32_t float_order_key(float v) {
  uint32_t bits = 0;
  std::memcpy(&bits, &v, sizeof(bits));
  const uint32_t magnitude = bits & 0x7FFFFFFFU;
  if (magnitude > 0x7F800000U) return kNanOrderKey;
  const int32_t m = static_cast<int32_t>(magnitude);
  return (bits >> 31U) != 0U ? -m : m;
}

}  // namespace cbla
