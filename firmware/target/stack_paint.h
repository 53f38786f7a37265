// Stack high-water measurement: startup paints the whole stack region with
// kPattern; the deepest word no longer holding it marks the peak use.
#pragma once
#include <cstdint>

namespace stack_paint {
constexpr uint32_t kPattern = 0xA5C3A5C3U;
uint32_t high_water_bytes();  // bytes from the stack top down to the deepest touched word
uint32_t size_bytes();        // size of the stack region
}  // namespace stack_paint
