#include <cstring>

#include "bus/transfer.h"

namespace bus {

uint16_t frames_for_payload(uint16_t size) {
  if (size > kMaxTransferPayload) {
    return 0U;
  }
  if (size <= kFramePayload) {
    return 1U;
  }
  return static_cast<uint16_t>((size + kCrcSize + kFramePayload - 1U) / kFramePayload);
}

bool TxQueue::init(CanFrame* storage, uint16_t capacity) {
  if (storage == nullptr || capacity == 0U) {
    return false;
  }
  frames_ = storage;
  capacity_ = capacity;
  size_ = 0U;
  counters_ = TxCounters{};
  return true;
}

void TxQueue::insert(const CanFrame& f) {
  // Descending ids; the new frame goes in front of (= is sent after) every
  // queued frame with the same or a lower id.
  uint16_t pos = 0U;
  while (pos < size_ && frames_[pos].id > f.id) {
    ++pos;
  }
  for (uint16_t i = size_; i > pos; --i) {
    frames_[i] = frames_[i - 1U];
  }
  frames_[pos] = f;
  ++size_;
}

bool TxQueue::push_transfer(uint32_t can_id, uint8_t transfer_id, const uint8_t* payload, uint16_t size) {
  if (frames_ == nullptr || (can_id & ~kExtendedIdMask) != 0U || size > kMaxTransferPayload ||
      (payload == nullptr && size != 0U)) {
    ++counters_.invalid;
    return false;
  }
  const uint16_t n = frames_for_payload(size);
  if (n > capacity_ - size_) {
    ++counters_.overflow;
    return false;
  }
  const uint8_t tid = transfer_id & kTransferIdMask;
  CanFrame f;
  f.id = can_id;
  if (n == 1U) {
    if (size != 0U) {
      std::memcpy(f.data, payload, size);
    }
    f.data[size] = make_tail(true, true, true, tid);
    f.len = static_cast<uint8_t>(size + 1U);
    insert(f);
  } else {
    const uint16_t crc = crc16_add(kCrcInitial, payload, size);
    const uint8_t crc_bytes[kCrcSize] = {static_cast<uint8_t>(crc >> 8U), static_cast<uint8_t>(crc & 0xFFU)};
    const uint16_t total = static_cast<uint16_t>(size + kCrcSize);
    bool toggle = true;
    uint16_t off = 0U;
    for (uint16_t k = 0U; k < n; ++k) {
      uint8_t len = 0U;
      while (len < kFramePayload && off < total) {
        f.data[len] = off < size ? payload[off] : crc_bytes[off - size];
        ++len;
        ++off;
      }
      f.data[len] = make_tail(k == 0U, k + 1U == n, toggle, tid);
      f.len = static_cast<uint8_t>(len + 1U);
      insert(f);
      toggle = !toggle;
    }
  }
  ++counters_.transfers;
  counters_.frames += n;
  return true;
}

const CanFrame* TxQueue::peek() const { return size_ == 0U ? nullptr : &frames_[size_ - 1U]; }

bool TxQueue::pop() {
  if (size_ == 0U) {
    return false;
  }
  --size_;
  return true;
}

bool Sender::init(TxQueue* queue, uint8_t local_node_id) {
  if (queue == nullptr || local_node_id < kMinNodeId || local_node_id > kMaxNodeId) {
    return false;
  }
  queue_ = queue;
  local_ = local_node_id;
  for (uint8_t& t : next_tid_) {
    t = 0U;
  }
  return true;
}

uint8_t Sender::next_transfer_id(Kind kind) const {
  const uint8_t i = static_cast<uint8_t>(kind);
  return i < kKindCount ? next_tid_[i] : 0U;
}

bool Sender::send(Kind kind, uint8_t destination, const uint8_t* payload, uint16_t size) {
  const uint8_t i = static_cast<uint8_t>(kind);
  if (queue_ == nullptr || i >= kKindCount) {
    return false;
  }
  CanId id;
  id.priority = default_priority(kind);
  id.kind = kind;
  id.destination = destination;
  id.source = local_;
  uint32_t raw = 0U;
  if (!make_id(id, &raw)) {
    queue_->note_invalid();
    return false;
  }
  if (!queue_->push_transfer(raw, next_tid_[i], payload, size)) {
    return false;
  }
  // The id advances only for transfers actually queued, so receivers see
  // consecutive ids for consecutive transfers.
  next_tid_[i] = static_cast<uint8_t>((next_tid_[i] + 1U) & kTransferIdMask);
  return true;
}

}  // namespace bus
