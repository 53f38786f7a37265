// A ByteMedium in RAM for the two-slot store's tests: erased (0xFF) at
// first, counts the bytes written, and can lose power after a given number
// of bytes (the byte at the cut optionally left half-written as garbage).
#pragma once
#include <cstddef>
#include <cstdint>
#include <vector>

#include "link/slot_store.h"

namespace cbla_test {

class RamMedium final : public boardlink::ByteMedium {
 public:
  explicit RamMedium(size_t size) : bytes(size, 0xFFU) {}

  bool read(size_t offset, uint8_t* buf, size_t len) override {
    if (offset + len > bytes.size()) return false;
    for (size_t i = 0; i < len; ++i) buf[i] = bytes[offset + i];
    return true;
  }
  bool write(size_t offset, const uint8_t* buf, size_t len) override {
    if (offset + len > bytes.size() || powered_off) return false;
    for (size_t i = 0; i < len; ++i) {
      if (budget == 0U) {
        powered_off = true;
        if (torn_garbage) bytes[offset + i] = static_cast<uint8_t>(buf[i] ^ 0xA5U);  // the interrupted byte
        return false;
      }
      if (budget > 0) --budget;
      bytes[offset + i] = buf[i];
      ++bytes_written;
    }
    return true;
  }

  std::vector<uint8_t> bytes;
  long budget = -1;  // bytes left before power fails; < 0: no cut
  bool torn_garbage = false;
  bool powered_off = false;
  size_t bytes_written = 0U;
};

}  // namespace cbla_test
