#include "link/slot_store.h"

#include "bus/crc16.h"

namespace boardlink {

namespace {

constexpr size_t kChunk = 32U;  // stack buffer for streaming over the medium

uint32_t get_u32(const uint8_t* p) {
  return static_cast<uint32_t>(p[0]) | (static_cast<uint32_t>(p[1]) << 8) | (static_cast<uint32_t>(p[2]) << 16) |
         (static_cast<uint32_t>(p[3]) << 24);
}

void put_u32(uint8_t* p, uint32_t v) {
  for (uint8_t i = 0U; i < 4U; ++i) p[i] = static_cast<uint8_t>((v >> (8U * i)) & 0xFFU);
}

// Serial-number order: a is later than b (wraps at 2^32).
bool later(uint32_t a, uint32_t b) { return a != b && static_cast<uint32_t>(a - b) < 0x80000000U; }

}  // namespace

bool TwoSlotStore::crc_of(size_t offset, size_t len, uint16_t* crc) {
  uint8_t chunk[kChunk];
  uint16_t c = bus::kCrcInitial;
  for (size_t done = 0U; done < len;) {
    const size_t n = len - done < kChunk ? len - done : kChunk;
    if (!medium_->read(offset + done, chunk, n)) return false;
    c = bus::crc16_add(c, chunk, n);
    done += n;
  }
  *crc = c;
  return true;
}

bool TwoSlotStore::equals(size_t offset, const uint8_t* expect, size_t len) {
  uint8_t chunk[kChunk];
  for (size_t done = 0U; done < len;) {
    const size_t n = len - done < kChunk ? len - done : kChunk;
    if (!medium_->read(offset + done, chunk, n)) return false;
    for (size_t i = 0U; i < n; ++i) {
      if (chunk[i] != expect[done + i]) return false;
    }
    done += n;
  }
  return true;
}

bool TwoSlotStore::inspect(int slot, SlotInfo* out) {
  *out = SlotInfo{};
  const size_t at = slot_offset(slot);
  uint8_t h[kSlotHeader];
  if (!medium_->read(at, h, sizeof(h))) return false;
  bool erased = true;
  for (uint8_t b : h) erased = erased && b == 0xFFU;
  if (erased) {
    // The whole slot must read erased for "nothing stored" (not just a header).
    uint8_t chunk[kChunk];
    const size_t total = cap_ + kSlotOverhead;
    for (size_t done = kSlotHeader; done < total && erased;) {
      const size_t n = total - done < kChunk ? total - done : kChunk;
      if (!medium_->read(at + done, chunk, n)) return false;
      for (size_t i = 0U; i < n; ++i) erased = erased && chunk[i] == 0xFFU;
      done += n;
    }
    out->erased = erased;
    return true;
  }
  if (h[0] != kSlotMagic0 || h[1] != kSlotMagic1) return true;  // never committed, or a save under way
  // From here the commit mark is whole: what fails below is damage.
  out->sequence = get_u32(&h[2]);
  out->damaged = true;
  const uint16_t length = static_cast<uint16_t>(h[6] | (h[7] << 8));
  if (length > cap_) return true;
  uint16_t crc = 0U;
  uint8_t stored[2];
  if (!crc_of(at + 2U, kSlotHeader - 2U + length, &crc) || !medium_->read(at + kSlotHeader + length, stored, 2U)) {
    return false;
  }
  if (crc != static_cast<uint16_t>((stored[0] << 8) | stored[1])) return true;
  out->valid = true;
  out->damaged = false;
  out->length = length;
  return true;
}

bool TwoSlotStore::scan() {
  scanned_ = false;
  newest_ = -1;
  sequence_ = 0U;
  newest_length_ = 0U;
  erased_ = false;
  newer_damaged_ = false;
  if (medium_ == nullptr) return false;
  SlotInfo s[2];
  if (!inspect(0, &s[0]) || !inspect(1, &s[1])) return false;
  erased_ = s[0].erased && s[1].erased;
  for (int i = 0; i < 2; ++i) {
    if (s[i].valid && (newest_ < 0 || later(s[i].sequence, sequence_))) {
      newest_ = i;
      sequence_ = s[i].sequence;
      newest_length_ = s[i].length;
    }
  }
  for (int i = 0; i < 2; ++i) {
    if (s[i].damaged && newest_ >= 0 && later(s[i].sequence, sequence_)) newer_damaged_ = true;
  }
  scanned_ = true;
  return true;
}

bool TwoSlotStore::load_newest(uint8_t* buf, size_t cap, size_t* len) {
  if (buf == nullptr || len == nullptr) return false;
  *len = 0U;
  if (!scan()) return false;
  if (newest_ < 0) return !erased_;       // erased: missing; anything else: corrupt
  if (newest_length_ > cap) return true;  // cannot hold it: reads as corrupt
  if (!medium_->read(slot_offset(newest_) + kSlotHeader, buf, newest_length_)) return false;
  *len = newest_length_;
  return true;
}

bool TwoSlotStore::save_to_older(const uint8_t* buf, size_t len) {
  if (buf == nullptr || len == 0U || len > cap_ || medium_ == nullptr) return false;
  if (!scanned_ && !scan()) return false;
  if (newest_ >= 0 && newest_length_ == len && equals(slot_offset(newest_) + kSlotHeader, buf, len)) {
    return true;  // already stored: spare the medium
  }
  const int target = newest_ == 0 ? 1 : 0;
  const uint32_t seq = newest_ >= 0 ? sequence_ + 1U : 1U;
  const size_t at = slot_offset(target);
  uint8_t h[kSlotHeader] = {0U, 0U};
  put_u32(&h[2], seq);
  h[6] = static_cast<uint8_t>(len & 0xFFU);
  h[7] = static_cast<uint8_t>(len >> 8);
  uint16_t crc = bus::crc16_add(bus::kCrcInitial, &h[2], kSlotHeader - 2U);
  crc = bus::crc16_add(crc, buf, len);
  const uint8_t crc_bytes[2] = {static_cast<uint8_t>(crc >> 8), static_cast<uint8_t>(crc & 0xFFU)};
  const uint8_t magic[2] = {kSlotMagic0, kSlotMagic1};
  scanned_ = false;                               // whatever happens below, look again before trusting the state
  const bool written = medium_->write(at, h, 2U)  // (1) invalidate the target slot
                       && medium_->write(at + 2U, &h[2], kSlotHeader - 2U) &&
                       medium_->write(at + kSlotHeader, buf, len) &&
                       medium_->write(at + kSlotHeader + len, crc_bytes, 2U)  // (2) the new contents
                       && medium_->write(at, magic, 2U);                      // (3) commit
  if (!written || !scan()) return false;
  return newest_ == target && sequence_ == seq && newest_length_ == len && equals(at + kSlotHeader, buf, len);
}

}  // namespace boardlink
