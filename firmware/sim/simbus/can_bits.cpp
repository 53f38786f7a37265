#include "simbus/can_bits.h"

namespace cbla::simbus {

uint16_t can_crc15(const uint8_t* bits, size_t count) {
  // Shift-register form from the CAN specification: feed each bit into the
  // top of the register and subtract the polynomial when it overflows.
  constexpr uint16_t kPoly = 0x4599U;
  uint16_t crc = 0U;
  for (size_t i = 0; i < count; ++i) {
    const bool in = (bits[i] & 1U) != 0U;
    const bool top = ((crc >> 14U) & 1U) != 0U;
    crc = static_cast<uint16_t>((crc << 1U) & 0x7FFFU);
    if (in != top) crc = static_cast<uint16_t>(crc ^ kPoly);
  }
  return crc;
}

namespace {

// Appends the `width` low bits of `value`, most significant first.
bool put_bits(uint8_t* bits, size_t capacity, uint32_t* n, uint32_t value, uint32_t width) {
  if (*n + width > capacity) return false;
  for (uint32_t i = width; i > 0U; --i) bits[(*n)++] = static_cast<uint8_t>((value >> (i - 1U)) & 1U);
  return true;
}

}  // namespace

uint32_t frame_bitstream(const bus::CanFrame& frame, uint8_t* bits, size_t capacity) {
  if (!bus::frame_is_valid(frame) || bits == nullptr) return 0U;
  uint32_t n = 0U;
  bool ok = put_bits(bits, capacity, &n, 0U, 1U);                 // SOF (dominant)
  ok = ok && put_bits(bits, capacity, &n, frame.id >> 18U, 11U);  // base identifier
  ok = ok && put_bits(bits, capacity, &n, 1U, 1U);                // SRR (recessive)
  ok = ok && put_bits(bits, capacity, &n, 1U, 1U);                // IDE (recessive: extended)
  ok = ok && put_bits(bits, capacity, &n, frame.id & 0x3FFFFU, 18U);
  ok = ok && put_bits(bits, capacity, &n, 0U, 1U);  // RTR (dominant: data frame)
  ok = ok && put_bits(bits, capacity, &n, 0U, 2U);  // r1, r0
  ok = ok && put_bits(bits, capacity, &n, frame.len, 4U);
  for (uint8_t i = 0; ok && i < frame.len; ++i) ok = put_bits(bits, capacity, &n, frame.data[i], 8U);
  if (!ok) return 0U;
  const uint16_t crc = can_crc15(bits, n);
  if (!put_bits(bits, capacity, &n, crc, kCrcBits)) return 0U;
  return n;
}

FrameBitInfo frame_bit_info(const bus::CanFrame& frame) {
  FrameBitInfo info;
  uint8_t bits[kMaxStuffableBits];
  const uint32_t n = frame_bitstream(frame, bits, sizeof bits);
  if (n == 0U) return info;
  info.stuffable_bits = n;
  info.crc = can_crc15(bits, n - kCrcBits);  // the CRC covers everything before it
  // Count stuff bits as the transmitter inserts them: the inserted bit is
  // the complement of the run and itself starts the next run.
  uint32_t stuff = 0U;
  uint8_t last = bits[0];
  uint32_t run = 1U;
  for (uint32_t i = 1U; i < n; ++i) {
    if (bits[i] == last) {
      ++run;
    } else {
      last = bits[i];
      run = 1U;
    }
    if (run == 5U) {
      ++stuff;
      last = static_cast<uint8_t>(last ^ 1U);
      run = 1U;
    }
  }
  info.stuff_bits = stuff;
  info.total_bits = n + stuff + kFixedTailBits + kIntermissionBits;
  return info;
}

}  // namespace cbla::simbus
