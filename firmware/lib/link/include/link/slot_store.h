// Torn-write-safe configuration storage: two slots with a sequence number
// on a byte-addressed medium (the Teensy's EEPROM emulation, the simulator's
// file, RAM in tests).
//
// Slot layout (kSlotOverhead bytes around the payload):
//   magic (2, 0xCB 0x5A) | sequence (4, LE) | payload length (2, LE) |
//   payload | CRC-16/CCITT-FALSE over sequence..payload (2, MSB first)
//
// A save goes to the slot that does not hold the newest valid copy, in three
// steps: (1) the slot's magic is cleared, (2) sequence, length, payload and
// CRC are written, (3) the magic is written last. Until step 3 has written
// its second byte the slot's magic is wrong, so power lost at any byte of a
// save leaves the other slot (the previous configuration) as the newest
// valid one; once the magic is whole, the new one is. The CRC is for bit
// rot, not for torn writes: a slot with a whole magic and a bad CRC (or
// length) is damage, and when it claims a later sequence than the slot
// loaded, newer_copy_damaged() says the configuration loaded is an older one. Load takes the valid slot with the later
// sequence number (serial-number order, so the 32-bit counter may wrap).
//
// The sequence number counts the saves over the medium's life: writes()
// reports it (wear), and it survives restarts.
#pragma once
#include <cstddef>
#include <cstdint>

#include "link/board_link.h"

namespace boardlink {

// Raw bytes at offsets. write() may stop partway (power lost): what it wrote
// before stays written, and it returns false.
class ByteMedium {
 public:
  virtual bool read(size_t offset, uint8_t* buf, size_t len) = 0;
  virtual bool write(size_t offset, const uint8_t* buf, size_t len) = 0;

 protected:
  ~ByteMedium() = default;
};

constexpr uint8_t kSlotMagic0 = 0xCBU;
constexpr uint8_t kSlotMagic1 = 0x5AU;
constexpr size_t kSlotHeader = 8U;  // magic, sequence, length
constexpr size_t kSlotOverhead = kSlotHeader + 2U;
// Bytes two slots for a payload of `payload_cap` bytes occupy.
constexpr size_t slot_area_size(size_t payload_cap) { return 2U * (payload_cap + kSlotOverhead); }

class TwoSlotStore final : public ConfigStore {
 public:
  // Slots at [base, base + slot_area_size(payload_cap)) of `medium`.
  TwoSlotStore(ByteMedium* medium, size_t base, size_t payload_cap) : medium_(medium), base_(base), cap_(payload_cap) {}

  // ConfigStore: false when both slots are erased (0xFF) or the medium
  // cannot be read; true with *len = 0 when something is stored but no slot
  // is valid (corrupt); else the newest valid payload.
  // (The overrides are inline, as BoardLink::Sink's: code built with RTTI,
  // e.g. the sanitizer build, then emits the type info this library cannot.)
  bool load(uint8_t* buf, size_t cap, size_t* len) override { return load_newest(buf, cap, len); }
  // Writes into the older slot; a payload equal to the newest one is not
  // written again. False when the write or its read-back fails.
  bool save(const uint8_t* buf, size_t len) override { return save_to_older(buf, len); }
  uint32_t writes() const override { return sequence_; }
  bool newer_copy_damaged() const override { return newer_damaged_; }

  // -1 when no slot is valid (after the last load/save).
  int newest_slot() const { return newest_; }

 private:
  struct SlotInfo {
    bool valid = false;
    bool erased = false;
    bool damaged = false;  // commit mark (magic) intact, but length or CRC wrong: not a torn save
    uint32_t sequence = 0U;
    uint16_t length = 0U;
  };
  size_t slot_offset(int slot) const { return base_ + static_cast<size_t>(slot) * (cap_ + kSlotOverhead); }
  bool inspect(int slot, SlotInfo* out);
  // Streams the CRC (or a comparison with `expect`) over medium bytes.
  bool crc_of(size_t offset, size_t len, uint16_t* crc);
  bool equals(size_t offset, const uint8_t* expect, size_t len);
  bool scan();
  bool load_newest(uint8_t* buf, size_t cap, size_t* len);
  bool save_to_older(const uint8_t* buf, size_t len);

  ByteMedium* medium_;
  size_t base_;
  size_t cap_;
  bool scanned_ = false;
  bool erased_ = false;  // both slots read erased at the last scan
  int newest_ = -1;
  bool newer_damaged_ = false;  // a damaged slot claims a later sequence than newest_ (or none is valid)
  uint32_t sequence_ = 0U;
  uint16_t newest_length_ = 0U;
};

}  // namespace boardlink
