#include <cstring>

#include "bus/transfer.h"
#include "support/invariant.h"

namespace bus {

namespace {

bool same_frame(const RxSlot& s, const CanFrame& f) {
  return f.len == s.last_len && f.len <= kMaxFrameData && std::memcmp(s.last, f.data, f.len) == 0;
}

void remember(RxSlot& s, const CanFrame& f, uint32_t now_ms) {
  s.last_len = f.len;
  std::memcpy(s.last, f.data, f.len <= kMaxFrameData ? f.len : kMaxFrameData);
  s.last_ms = now_ms;
}

// The rest of this transfer is dropped without further counting.
void discard(RxSlot& s, uint8_t tid, uint32_t now_ms) {
  s.state = RxSlot::State::kDiscard;
  s.transfer_id = tid;
  s.last_ms = now_ms;
}

}  // namespace

bool Reassembler::init(RxSlot* slots, uint8_t slot_count, const RxConfig& config) {
  if (slots == nullptr || slot_count == 0U || config.timeout_ms == 0U || config.local_node_id > kMaxNodeId) {
    return false;
  }
  slots_ = slots;
  slot_count_ = slot_count;
  for (uint8_t i = 0U; i < slot_count_; ++i) {
    slots_[i].state = RxSlot::State::kFree;
  }
  config_ = config;
  counters_ = RxCounters{};
  return true;
}

bool Reassembler::expired(const RxSlot& s, uint32_t now_ms) const {
  // Unsigned difference: correct across a wrap of the caller's clock.
  return static_cast<uint32_t>(now_ms - s.last_ms) > config_.timeout_ms;
}

RxSlot* Reassembler::find(uint32_t key) {
  for (uint8_t i = 0U; i < slot_count_; ++i) {
    if (slots_[i].state != RxSlot::State::kFree && slots_[i].key == key) {
      return &slots_[i];
    }
  }
  return nullptr;
}

RxSlot* Reassembler::allocate(uint32_t key, uint32_t now_ms) {
  RxSlot* pick = nullptr;
  for (uint8_t i = 0U; i < slot_count_ && pick == nullptr; ++i) {
    if (slots_[i].state == RxSlot::State::kFree) {
      pick = &slots_[i];
    }
  }
  // None free: a live transfer keeps its slot; of the expired slots and those
  // of finished transfers (kept only for duplicate detection), take the one
  // idle longest, between equals the higher key. The choice depends on the
  // traffic alone, not on where a slot sits in the array (proto/README.md).
  if (pick == nullptr) {
    uint32_t pick_idle = 0U;
    for (uint8_t i = 0U; i < slot_count_; ++i) {
      RxSlot& s = slots_[i];
      const uint32_t idle = static_cast<uint32_t>(now_ms - s.last_ms);
      const bool candidate = s.state == RxSlot::State::kDone || expired(s, now_ms);
      if (candidate && (pick == nullptr || idle > pick_idle || (idle == pick_idle && s.key > pick->key))) {
        pick = &s;
        pick_idle = idle;
      }
    }
  }
  if (pick != nullptr) {
    if (pick->state == RxSlot::State::kActive) {
      ++counters_.timeouts;  // only an expired transfer in progress can be taken
    }
    pick->state = RxSlot::State::kFree;
    pick->key = key;
    pick->size = 0U;
    pick->last_len = 0U;
  }
  return pick;
}

void Reassembler::expire(uint32_t now_ms) {
  for (uint8_t i = 0U; i < slot_count_; ++i) {
    RxSlot& s = slots_[i];
    if (s.state != RxSlot::State::kFree && expired(s, now_ms)) {
      if (s.state == RxSlot::State::kActive) {
        ++counters_.timeouts;
      }
      s.state = RxSlot::State::kFree;
    }
  }
}

bool Reassembler::push(const CanFrame& frame, uint32_t now_ms, RxTransfer* out) {
  ++counters_.frames;
  CanId id;
  if (out == nullptr || !frame_is_valid(frame) || frame.len == 0U || parse_id(frame.id, &id) != IdError::kOk) {
    ++counters_.malformed;
    return false;
  }
  if (!config_.promiscuous && id.destination != kBroadcastId && id.destination != config_.local_node_id) {
    ++counters_.ignored;
    return false;
  }
  const uint8_t tail = frame.data[frame.len - 1U];
  const bool start_flag = (tail & kTailStart) != 0U;
  const bool end_flag = (tail & kTailEnd) != 0U;
  const uint8_t tid = tail & kTransferIdMask;
  const uint32_t key = transfer_key(frame.id);

  if (start_flag && end_flag) {
    if ((tail & kTailToggle) == 0U) {
      ++counters_.toggle_errors;
      return false;
    }
    // A new transfer from this sender ends whatever it had in progress.
    RxSlot* s = find(key);
    if (s != nullptr) {
      if (s->state == RxSlot::State::kActive) {
        if (expired(*s, now_ms)) {
          ++counters_.timeouts;
        } else {
          ++counters_.interrupted;
        }
      }
      s->state = RxSlot::State::kFree;
    }
    const uint8_t n = static_cast<uint8_t>(frame.len - 1U);
    std::memcpy(single_, frame.data, n);
    out->id = id;
    out->transfer_id = tid;
    out->timestamp_ms = now_ms;
    out->payload = single_;
    out->size = n;
    ++counters_.transfers;
    return true;
  }
  if (start_flag) {
    start(frame, key, tid, now_ms);
    return false;  // a start frame never completes a multi-frame transfer
  }
  return resume(frame, key, id, tail, now_ms, out);
}

void Reassembler::start(const CanFrame& f, uint32_t key, uint8_t tid, uint32_t now_ms) {
  RxSlot* s = find(key);
  if (s != nullptr) {
    if (expired(*s, now_ms)) {
      if (s->state == RxSlot::State::kActive) {
        ++counters_.timeouts;
      }
    } else if (s->state == RxSlot::State::kActive && same_frame(*s, f)) {
      ++counters_.duplicates;  // the start frame seen twice
      return;
    } else if (s->state == RxSlot::State::kDiscard && s->transfer_id == tid) {
      ++counters_.discarded;  // repeat of a start frame already rejected
      s->last_ms = now_ms;
      return;
    } else if (s->state == RxSlot::State::kActive) {
      ++counters_.interrupted;
    }
    s->size = 0U;
    s->last_len = 0U;
  } else {
    s = allocate(key, now_ms);
    if (s == nullptr) {
      ++counters_.no_free_slot;
      return;
    }
  }
  s->key = key;
  if (f.len != kMaxFrameData) {
    ++counters_.malformed;  // only the final frame may be short
    discard(*s, tid, now_ms);
    return;
  }
  if ((f.data[f.len - 1U] & kTailToggle) == 0U) {
    ++counters_.toggle_errors;  // the first frame has toggle 1
    discard(*s, tid, now_ms);
    return;
  }
  s->state = RxSlot::State::kActive;
  s->transfer_id = tid;
  s->toggle = true;
  s->first_ms = now_ms;
  std::memcpy(s->buf, f.data, kFramePayload);
  s->size = kFramePayload;
  remember(*s, f, now_ms);
}

bool Reassembler::resume(const CanFrame& f, uint32_t key, const CanId& id, uint8_t tail, uint32_t now_ms,
                         RxTransfer* out) {
  const bool end_flag = (tail & kTailEnd) != 0U;
  const bool toggle = (tail & kTailToggle) != 0U;
  const uint8_t tid = tail & kTransferIdMask;
  RxSlot* s = find(key);
  if (s == nullptr) {
    ++counters_.missing_start;
    return false;
  }
  if (expired(*s, now_ms)) {
    if (s->state == RxSlot::State::kActive && s->transfer_id == tid) {
      ++counters_.timeouts;  // the rest of this late transfer is discarded
      discard(*s, tid, now_ms);
    } else {
      ++counters_.missing_start;
      s->state = RxSlot::State::kFree;
    }
    return false;
  }
  switch (s->state) {
    case RxSlot::State::kDone:
      if (same_frame(*s, f)) {
        ++counters_.duplicates;  // the end frame seen twice
      } else {
        ++counters_.missing_start;
      }
      return false;
    case RxSlot::State::kDiscard:
      if (s->transfer_id == tid) {
        ++counters_.discarded;
        s->last_ms = now_ms;
      } else {
        ++counters_.missing_start;
      }
      return false;
    case RxSlot::State::kFree: CBLA_UNREACHABLE("find() returns only slots in use"); return false;
    case RxSlot::State::kActive: break;
  }
  if (tid != s->transfer_id) {
    ++counters_.missing_start;  // a later transfer whose start was lost; keep this one
    return false;
  }
  if (same_frame(*s, f)) {
    ++counters_.duplicates;
    return false;
  }
  if (toggle == s->toggle) {
    ++counters_.toggle_errors;  // a frame went missing in between
    discard(*s, tid, now_ms);
    return false;
  }
  if (!end_flag && f.len != kMaxFrameData) {
    ++counters_.malformed;
    discard(*s, tid, now_ms);
    return false;
  }
  const uint8_t n = static_cast<uint8_t>(f.len - 1U);
  if (static_cast<size_t>(s->size) + n > sizeof(s->buf)) {
    ++counters_.oversize;
    discard(*s, tid, now_ms);
    return false;
  }
  std::memcpy(&s->buf[s->size], f.data, n);
  s->size = static_cast<uint16_t>(s->size + n);
  s->toggle = toggle;
  remember(*s, f, now_ms);
  if (!end_flag) {
    return false;
  }
  s->state = RxSlot::State::kDone;
  // CRC over payload + its big-endian CRC is 0 for an intact transfer.
  if (s->size < kCrcSize || crc16_add(kCrcInitial, s->buf, s->size) != 0U) {
    ++counters_.crc_errors;
    return false;
  }
  out->id = id;
  out->transfer_id = tid;
  out->timestamp_ms = s->first_ms;
  out->payload = s->buf;
  out->size = static_cast<uint16_t>(s->size - kCrcSize);
  ++counters_.transfers;
  return true;
}

}  // namespace bus
