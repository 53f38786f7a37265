// One classic CAN 2.0B frame as every layer of the project sees it: the
// transfer layer, the simulated bus, the socketcand server and the Teensy
// FlexCAN glue. 29-bit identifier, up to 8 data bytes.
#pragma once
#include <cstdint>

#include "bus/wire_constants.h"  // kExtendedIdMask, kMaxFrameData

namespace bus {

struct CanFrame {
  uint32_t id = 0U;  // 29-bit extended identifier (always extended on this bus)
  uint8_t len = 0U;  // 0..8
  uint8_t data[kMaxFrameData] = {};
};

inline bool frame_is_valid(const CanFrame& f) { return f.len <= kMaxFrameData && (f.id & ~kExtendedIdMask) == 0U; }

}  // namespace bus
