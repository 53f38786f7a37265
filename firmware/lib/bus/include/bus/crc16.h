// CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, no reflection, no final xor
// (check value over "123456789" = 0x29B1). Multi-frame transfers append it,
// most significant byte first, after the payload; running the CRC over
// payload + CRC then gives 0, which is how the receiver checks it.
#pragma once
#include <cstddef>
#include <cstdint>

#include "bus/wire_constants.h"  // kCrcInitial, kCrcSize

namespace bus {

// Continues `crc` over `len` bytes; start with kCrcInitial. `data` may be
// null only when len is 0.
uint16_t crc16_add(uint16_t crc, const uint8_t* data, size_t len);

}  // namespace bus
