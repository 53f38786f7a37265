#include "bus/crc16.h"

namespace bus {

namespace {

// 256-entry table built at compile time: 512 bytes of flash buy ~5x speed
// over the bitwise loop on a Cortex-M4 (tree dumps push ~300-byte payloads).
struct CrcTable {
  uint16_t v[256];
};

constexpr CrcTable make_table() {
  CrcTable t{};
  for (uint32_t i = 0U; i < 256U; ++i) {
    uint32_t c = i << 8U;
    for (int b = 0; b < 8; ++b) {
      c = (c & 0x8000U) != 0U ? ((c << 1U) ^ 0x1021U) : (c << 1U);
    }
    t.v[i] = static_cast<uint16_t>(c & 0xFFFFU);
  }
  return t;
}

constexpr CrcTable kTable = make_table();
static_assert(kTable.v[1] == 0x1021U, "table entry 1 is the polynomial");

}  // namespace

uint16_t crc16_add(uint16_t crc, const uint8_t* data, size_t len) {
  if (data == nullptr) {
    return crc;
  }
  for (size_t i = 0U; i < len; ++i) {
    const uint8_t idx = static_cast<uint8_t>((crc >> 8U) ^ data[i]);
    crc = static_cast<uint16_t>((crc << 8U) ^ kTable.v[idx]);
  }
  return crc;
}

}  // namespace bus
