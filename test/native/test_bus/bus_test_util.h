// Helpers shared by the bus unit tests: build frames and transfers by hand.
#pragma once
#include <gtest/gtest.h>

#include <cstdint>
#include <cstring>
#include <vector>

#include "bus/can_id.h"
#include "bus/transfer.h"

namespace bus_test {

inline uint32_t id_of(bus::Kind kind, uint8_t source, uint8_t destination = 0) {
  bus::CanId id;
  id.priority = bus::default_priority(kind);
  id.kind = kind;
  id.source = source;
  id.destination = destination;
  uint32_t raw = 0;
  if (!bus::make_id(id, &raw)) ADD_FAILURE() << "test identifier out of range";
  return raw;
}

inline std::vector<uint8_t> pattern(size_t n, uint8_t seed) {
  std::vector<uint8_t> v(n);
  for (size_t i = 0; i < n; ++i) {
    v[i] = static_cast<uint8_t>(seed + i * 7u);
  }
  return v;
}

// The frames of one transfer, via the real TX queue.
inline std::vector<bus::CanFrame> frames_of(uint32_t can_id, uint8_t tid, const std::vector<uint8_t>& payload) {
  static bus::CanFrame storage[bus::kMaxTransferFrames];
  bus::TxQueue q;
  if (!q.init(storage, bus::kMaxTransferFrames) ||
      !q.push_transfer(can_id, tid, payload.data(), static_cast<uint16_t>(payload.size())))
    ADD_FAILURE() << "the TX queue refused a test transfer";
  std::vector<bus::CanFrame> out;
  while (const bus::CanFrame* f = q.peek()) {
    out.push_back(*f);
    q.pop();
  }
  return out;
}

}  // namespace bus_test
