// Bit-level length of a classic CAN 2.0B extended data frame.
//
// The simulated bus charges every frame its real time on the wire, so the
// length is computed on the actual bitstream rather than a worst-case
// formula: SOF, 11-bit base id, SRR, IDE, 18-bit id extension, RTR, r1, r0,
// DLC, data, then the CRC-15 computed over those bits. Bit stuffing (one
// complementary bit after five equal bits) applies from SOF to the end of
// the CRC sequence; the CRC delimiter, ACK slot, ACK delimiter, 7-bit EOF and
// the 3-bit intermission are fixed-form and never stuffed.
#pragma once
#include <cstddef>
#include <cstdint>

#include "bus/can_frame.h"

namespace cbla::simbus {

// Fixed-form tail: CRC delimiter 1 + ACK slot 1 + ACK delimiter 1 + EOF 7.
constexpr uint32_t kFixedTailBits = 10U;
constexpr uint32_t kIntermissionBits = 3U;
// Header of an extended data frame before the data field:
// SOF 1 + base id 11 + SRR 1 + IDE 1 + id extension 18 + RTR 1 + r1 r0 2 + DLC 4.
constexpr uint32_t kExtendedHeaderBits = 39U;
constexpr uint32_t kCrcBits = 15U;
// Longest stuffable region: header + 8 data bytes + CRC.
constexpr uint32_t kMaxStuffableBits = kExtendedHeaderBits + 8U * bus::kMaxFrameData + kCrcBits;
static_assert(kMaxStuffableBits == 118U, "extended frame layout");

// CAN CRC-15 (x^15 + x^14 + x^10 + x^8 + x^7 + x^4 + x^3 + 1, init 0) over
// `count` bits, one bit (0 or 1) per byte of `bits`, first transmitted first.
uint16_t can_crc15(const uint8_t* bits, size_t count);

struct FrameBitInfo {
  uint32_t stuffable_bits = 0U;  // SOF .. end of CRC, before stuffing
  uint32_t stuff_bits = 0U;      // stuff bits inserted in that region
  uint16_t crc = 0U;             // the frame's CRC-15
  uint32_t total_bits = 0U;      // everything, including the 3-bit intermission

  // Bits from SOF to the end of EOF: the instant receivers accept the frame.
  uint32_t bits_to_end_of_frame() const { return total_bits - kIntermissionBits; }
};

// Writes the unstuffed bitstream SOF .. end of CRC into `bits` (capacity
// kMaxStuffableBits). Returns the number of bits, 0 for an invalid frame.
uint32_t frame_bitstream(const bus::CanFrame& frame, uint8_t* bits, size_t capacity);

// Full analysis; an invalid frame (len > 8 or id over 29 bits) gives total_bits 0.
FrameBitInfo frame_bit_info(const bus::CanFrame& frame);

// Convenience: total bits on the bus including intermission (0 if invalid).
inline uint32_t frame_bits(const bus::CanFrame& frame) { return frame_bit_info(frame).total_bits; }

}  // namespace cbla::simbus
