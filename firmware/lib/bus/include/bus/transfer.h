// Transfer layer: one message payload <-> one or more CAN frames.
//
// Every frame's last data byte is the tail byte:
//   bit 7 start of transfer, bit 6 end of transfer, bit 5 toggle,
//   bits 4..0 transfer id (per sender and kind, +1 per transfer, wraps at 32).
// A payload of up to 7 bytes is one frame (start = end = toggle = 1, no CRC).
// A longer payload is followed by its CRC-16/CCITT-FALSE (bus/crc16.h) and
// cut into 7-byte pieces; every frame but the last carries exactly 8 bytes,
// the toggle starts at 1 and alternates.
//
// Memory is the caller's: the TX queue and the reassembler are initialised
// with arrays the caller owns (static or stack), nothing is allocated.
#pragma once
#include <cstddef>
#include <cstdint>

#include "bus/can_frame.h"
#include "bus/can_id.h"
#include "bus/crc16.h"

namespace bus {

constexpr uint8_t kFramePayload = kMaxFrameData - 1U;  // data bytes per frame besides the tail
// kMaxTransferPayload, the largest payload of one transfer (384 bytes), and
// the tail-byte bits come from proto/cbla.proto (bus/wire_constants.h). Every
// message's nanopb maximum size fits (static_assert in messages.cpp); the
// biggest nanopb bound is TreeRegion's 325 bytes.
constexpr uint16_t kMaxTransferFrames =
    static_cast<uint16_t>((kMaxTransferPayload + kCrcSize + kFramePayload - 1U) / kFramePayload);
static_assert(kMaxTransferFrames == 56U, "384 + 2 CRC bytes in 7-byte pieces");
// kDefaultTransferTimeoutMs: the longest gap between two frames of one
// transfer before it is abandoned (bus/wire_constants.h).

constexpr uint8_t make_tail(bool start, bool end, bool toggle, uint8_t transfer_id) {
  return static_cast<uint8_t>((start ? kTailStart : 0U) | (end ? kTailEnd : 0U) | (toggle ? kTailToggle : 0U) |
                              (transfer_id & kTransferIdMask));
}

// Number of frames a payload of `size` bytes becomes (0 when too large).
uint16_t frames_for_payload(uint16_t size);

// ---------------------------------------------------------------- transmit

struct TxCounters {
  uint32_t transfers = 0U;  // transfers queued
  uint32_t frames = 0U;     // frames queued
  uint32_t overflow = 0U;   // transfers refused because their frames did not fit
  uint32_t invalid = 0U;    // transfers refused: bad identifier or payload too large
};

// Bounded queue of frames, lowest CAN id first (the order arbitration would
// pick), first-in first-out among equal ids, so the frames of one transfer
// leave in order. A transfer is queued whole or not at all.
class TxQueue {
 public:
  // `storage` holds `capacity` frames and must outlive the queue.
  [[nodiscard]] bool init(CanFrame* storage, uint16_t capacity);

  // Splits `payload` (size 0..kMaxTransferPayload; null only when size is 0)
  // into frames with identifier `can_id` and the given transfer id.
  [[nodiscard]] bool push_transfer(uint32_t can_id, uint8_t transfer_id, const uint8_t* payload, uint16_t size);

  // Next frame to send, or null when empty. Pop it once the controller took it.
  const CanFrame* peek() const;
  bool pop();

  uint16_t size() const { return size_; }
  uint16_t capacity() const { return capacity_; }
  const TxCounters& counters() const { return counters_; }
  // For layers above that refuse a transfer before it reaches the queue.
  void note_invalid() { ++counters_.invalid; }

 private:
  void insert(const CanFrame& f);

  // Kept sorted by descending id, oldest last among equal ids: the next frame
  // is at the back, so pop() moves nothing.
  CanFrame* frames_ = nullptr;
  uint16_t capacity_ = 0U;
  uint16_t size_ = 0U;
  TxCounters counters_{};
};

// The sending side of one board (or the host): its node id and the rolling
// transfer id of each kind.
class Sender {
 public:
  [[nodiscard]] bool init(TxQueue* queue, uint8_t local_node_id);
  // Queues one transfer of `kind` to `destination` at the kind's default
  // priority. False when the identifier is invalid for this kind or the
  // queue is full (counted in the queue's counters).
  [[nodiscard]] bool send(Kind kind, uint8_t destination, const uint8_t* payload, uint16_t size);
  uint8_t next_transfer_id(Kind kind) const;
  uint8_t local_node_id() const { return local_; }
  TxQueue* queue() const { return queue_; }

 private:
  TxQueue* queue_ = nullptr;
  uint8_t local_ = 0U;
  uint8_t next_tid_[kKindCount] = {};
};

// ----------------------------------------------------------------- receive

struct RxCounters {
  uint32_t frames = 0U;     // every frame pushed
  uint32_t transfers = 0U;  // complete transfers delivered
  uint32_t ignored = 0U;    // frames addressed to another board (not an error)
  uint32_t discarded = 0U;  // later frames of a transfer already dropped (not counted again)
  // Drops, each counted once per event:
  uint32_t malformed = 0U;      // invalid id, length 0 or > 8, short non-final frame
  uint32_t missing_start = 0U;  // continuation without a start frame
  uint32_t toggle_errors = 0U;  // frame lost or out of order
  uint32_t duplicates = 0U;     // frame identical to the previous one of the transfer
  uint32_t crc_errors = 0U;
  uint32_t oversize = 0U;  // transfer longer than the slot
  uint32_t timeouts = 0U;  // gap between frames longer than the timeout
  uint32_t no_free_slot = 0U;
  uint32_t interrupted = 0U;    // sender started a new transfer before ending this one
  uint32_t decode_errors = 0U;  // undecodable protobuf (counted by decode_transfer)
  uint32_t range_errors = 0U;   // field values outside the wire contract (ditto)

  uint32_t dropped() const {
    return malformed + missing_start + toggle_errors + duplicates + crc_errors + oversize + timeouts + no_free_slot +
           interrupted + decode_errors + range_errors;
  }
};

struct RxConfig {
  uint8_t local_node_id = 0U;  // frames for other destinations are ignored ...
  bool promiscuous = false;    // ... unless this is set (host, logger)
  uint32_t timeout_ms = kDefaultTransferTimeoutMs;
};

// Reassembly state of one (kind, destination, source); storage only, the
// caller allocates an array of them for the Reassembler.
struct RxSlot {
  enum class State : uint8_t { kFree, kActive, kDiscard, kDone };
  State state = State::kFree;
  uint8_t transfer_id = 0U;
  bool toggle = false;  // toggle of the last accepted frame
  uint8_t last_len = 0U;
  uint32_t key = 0U;  // transfer_key() of the identifier
  uint32_t first_ms = 0U;
  uint32_t last_ms = 0U;
  uint16_t size = 0U;                // payload + CRC bytes so far
  uint8_t last[kMaxFrameData] = {};  // last accepted frame, for duplicate detection
  uint8_t buf[kMaxTransferPayload + kCrcSize] = {};
};

struct RxTransfer {
  CanId id;  // of the completing frame (its priority; kind and addresses are the key)
  uint8_t transfer_id = 0U;
  uint32_t timestamp_ms = 0U;        // arrival of the first frame
  const uint8_t* payload = nullptr;  // valid until the next push()/expire()
  uint16_t size = 0U;                // CRC removed
};

// Rebuilds transfers from frames of many senders at once. Single-frame
// transfers need no slot; a multi-frame transfer holds one slot from its
// start frame to its end frame. Every rejected frame or transfer is counted
// in exactly one counter and leaves all other slots untouched.
class Reassembler {
 public:
  // `slots` holds `slot_count` (>= 1) entries and must outlive the reassembler.
  [[nodiscard]] bool init(RxSlot* slots, uint8_t slot_count, const RxConfig& config);

  // Feeds one received frame with the caller's clock (ms, may wrap). Returns
  // true and fills *out when the frame completes a transfer.
  [[nodiscard]] bool push(const CanFrame& frame, uint32_t now_ms, RxTransfer* out);

  // Frees slots idle longer than the timeout (in-progress ones are counted
  // as timeouts). push() does this lazily; call it when the bus is quiet.
  void expire(uint32_t now_ms);

  const RxCounters& counters() const { return counters_; }
  // A delivered transfer whose payload the message layer refused
  // (decode_transfer() calls these): counted here, with every other drop.
  void count_undecodable() { ++counters_.decode_errors; }
  void count_out_of_range() { ++counters_.range_errors; }
  const RxConfig& config() const { return config_; }

 private:
  RxSlot* find(uint32_t key);
  RxSlot* allocate(uint32_t key, uint32_t now_ms);
  bool expired(const RxSlot& s, uint32_t now_ms) const;
  void start(const CanFrame& f, uint32_t key, uint8_t tid, uint32_t now_ms);
  bool resume(const CanFrame& f, uint32_t key, const CanId& id, uint8_t tail, uint32_t now_ms, RxTransfer* out);

  RxSlot* slots_ = nullptr;
  uint8_t slot_count_ = 0U;
  RxConfig config_{};
  RxCounters counters_{};
  uint8_t single_[kFramePayload] = {};  // payload of the last single-frame transfer
};

}  // namespace bus
