// Bit length of extended CAN frames: CRC-15 against the published check
// value, hand-derived stuffing for known frames, and an independent
// reference implementation (polynomial long division, explicit stuffed
// bitstream) over many random frames.
#include <gtest/gtest.h>

#include <cstdint>
#include <vector>

#include "cbla/prng.h"
#include "simbus/can_bits.h"

using cbla::simbus::can_crc15;
using cbla::simbus::frame_bit_info;
using cbla::simbus::FrameBitInfo;

namespace {

bus::CanFrame make(uint32_t id, std::vector<uint8_t> data) {
  bus::CanFrame f;
  f.id = id;
  f.len = static_cast<uint8_t>(data.size());
  for (size_t i = 0; i < data.size(); ++i) f.data[i] = data[i];
  return f;
}

// --- Independent reference ---------------------------------------------
void push(std::vector<int>* v, uint32_t value, int width) {
  for (int i = width - 1; i >= 0; --i) v->push_back(static_cast<int>((value >> i) & 1U));
}

std::vector<int> ref_unstuffed_without_crc(const bus::CanFrame& f) {
  std::vector<int> b;
  push(&b, 0, 1);                // SOF
  push(&b, f.id >> 18, 11);      // base id
  push(&b, 1, 1);                // SRR
  push(&b, 1, 1);                // IDE
  push(&b, f.id & 0x3FFFF, 18);  // extension
  push(&b, 0, 3);                // RTR r1 r0
  push(&b, f.len, 4);            // DLC
  for (int i = 0; i < f.len; ++i) push(&b, f.data[i], 8);
  return b;
}

// CRC as the remainder of M(x) * x^15 divided by the generator, by long
// division on a bit vector (not the shift register the bus uses).
uint32_t ref_crc(const std::vector<int>& msg) {
  const int gen[16] = {1, 1, 0, 0, 0, 1, 0, 1, 1, 0, 0, 1, 1, 0, 0, 1};  // x^15+x^14+x^10+x^8+x^7+x^4+x^3+1
  std::vector<int> r = msg;
  r.insert(r.end(), 15, 0);
  for (size_t i = 0; i + 15 < r.size(); ++i) {
    if (r[i] == 0) continue;
    for (int j = 0; j < 16; ++j) r[i + j] ^= gen[j];
  }
  uint32_t crc = 0;
  for (size_t i = r.size() - 15; i < r.size(); ++i) crc = (crc << 1) | static_cast<uint32_t>(r[i]);
  return crc;
}

// Builds the stuffed stream explicitly and returns its length.
size_t ref_stuffed_len(const std::vector<int>& bits) {
  std::vector<int> out;
  int run = 0;
  int prev = -1;
  for (int b : bits) {
    out.push_back(b);
    run = (b == prev) ? run + 1 : 1;
    prev = b;
    if (run == 5) {
      out.push_back(1 - b);
      prev = 1 - b;
      run = 1;
    }
  }
  return out.size();
}

}  // namespace

TEST(CanBits, Crc15MatchesCatalogueCheckValue) {
  // CRC-15/CAN in the CRC catalogue: check("123456789") = 0x059E.
  std::vector<uint8_t> bits;
  for (char c : std::string("123456789")) {
    for (int i = 7; i >= 0; --i) bits.push_back(static_cast<uint8_t>((static_cast<uint8_t>(c) >> i) & 1U));
  }
  EXPECT_EQ(can_crc15(bits.data(), bits.size()), 0x059E);
}

TEST(CanBits, AllZeroFrameHeavyStuffingHandComputed) {
  // id 0, 8 bytes 0x00. Unstuffed: 12 zeros (SOF + base id), SRR IDE "11",
  // 21 zeros (extension + RTR r1 r0), DLC "1000", 64 zeros, CRC.
  // Stuff bits: 12 zeros -> 2 (after zeros 5 and 10; the stuffed '1's break
  // the runs); 21 zeros -> 4; the DLC's three trailing zeros plus the first
  // two data zeros -> 1, then 62 zeros -> 12 (one per 5). Data/DLC: 13.
  // CRC = 0x3DAF = 011110110101111: the leading 0 extends the 2 leftover
  // zeros to a run of 3, no run of 5 -> 0. Total stuff = 2 + 4 + 13 = 19.
  // Length: 103 + 15 CRC + 19 stuff + 10 tail + 3 intermission = 150 bits.
  const FrameBitInfo info = frame_bit_info(make(0, {0, 0, 0, 0, 0, 0, 0, 0}));
  EXPECT_EQ(info.crc, 0x3DAF);
  EXPECT_EQ(info.stuffable_bits, 118u);
  EXPECT_EQ(info.stuff_bits, 19u);
  EXPECT_EQ(info.total_bits, 150u);
  EXPECT_EQ(info.bits_to_end_of_frame(), 147u);
}

TEST(CanBits, AlternatingDataHardlyStuffsHandComputed) {
  // Same header (6 stuff bits: 2 + 4), DLC "1000" then data 0x55 =
  // 01010101...: the DLC zeros and the first data zero make a run of 4, then
  // the data alternates. CRC = 0x5C9E = 101110010011110, longest run 4.
  // Total stuff = 6; length = 118 + 6 + 13 = 137 bits.
  const FrameBitInfo info = frame_bit_info(make(0, {0x55, 0x55, 0x55, 0x55, 0x55, 0x55, 0x55, 0x55}));
  EXPECT_EQ(info.crc, 0x5C9E);
  EXPECT_EQ(info.stuff_bits, 6u);
  EXPECT_EQ(info.total_bits, 137u);
}

TEST(CanBits, StuffBitStartsTheNextRunHandComputed) {
  // id 0x100, no data: 12 zeros -> 2 stuff; "11"; extension
  // 000000000 1 00000000: 9 zeros -> 1 stuff (a '1'), 4 zeros, '1';
  // 8 zeros + RTR r1 r0 + DLC 0000 = 15 zeros -> 3 stuff, the last one a '1'
  // right before CRC = 0x7E1A = 111111000011010. That stuffed '1' plus the
  // first four CRC '1's is a run of 5 -> 1 more stuff bit.
  // Total stuff = 2 + 1 + 3 + 1 = 7; length = 54 + 7 + 13 = 74 bits.
  const FrameBitInfo info = frame_bit_info(make(0x100, {}));
  EXPECT_EQ(info.crc, 0x7E1A);
  EXPECT_EQ(info.stuffable_bits, 54u);
  EXPECT_EQ(info.stuff_bits, 7u);
  EXPECT_EQ(info.total_bits, 74u);
}

TEST(CanBits, InvalidFramesHaveNoLength) {
  bus::CanFrame f = make(0x1FFFFFFF, {1});
  EXPECT_GT(frame_bit_info(f).total_bits, 0u);
  f.id = 0x20000000;  // 30 bits
  EXPECT_EQ(frame_bit_info(f).total_bits, 0u);
  f.id = 1;
  f.len = 9;
  EXPECT_EQ(frame_bit_info(f).total_bits, 0u);
}

TEST(CanBits, MatchesIndependentReferenceOnRandomFrames) {
  cbla::Prng rng(2024);
  for (int n = 0; n < 5000; ++n) {
    bus::CanFrame f;
    f.id = rng.next_u32() & bus::kExtendedIdMask;
    // Bias towards runs: half the frames use sparse ids/data.
    if (n % 2 == 0) f.id &= rng.next_u32() & rng.next_u32();
    f.len = static_cast<uint8_t>(rng.below(9));
    for (int i = 0; i < f.len; ++i) {
      f.data[i] = static_cast<uint8_t>(rng.next_u32());
      if (n % 3 == 0) f.data[i] = (rng.below(2) == 0U) ? 0x00 : 0xFF;
    }
    std::vector<int> bits = ref_unstuffed_without_crc(f);
    const uint32_t crc = ref_crc(bits);
    push(&bits, crc, 15);
    const size_t stuffed = ref_stuffed_len(bits);
    const FrameBitInfo info = frame_bit_info(f);
    ASSERT_EQ(info.crc, crc) << "frame " << n;
    ASSERT_EQ(info.stuffable_bits, bits.size());
    ASSERT_EQ(info.total_bits, stuffed + 13u) << "frame " << n;
    // Textbook bounds (Davis et al. 2007): 67 + 8n .. 67 + 8n + floor((53 + 8n) / 4).
    const uint32_t lo = 67u + 8u * f.len;
    EXPECT_GE(info.total_bits, lo);
    EXPECT_LE(info.total_bits, lo + (53u + 8u * f.len) / 4u);
  }
}
