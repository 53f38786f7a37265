// libFuzzer target over the whole bus receive path: bytes -> a sequence of
// CAN frames with timestamps -> two reassemblers (a board that filters by
// destination, a promiscuous host) -> decode of every kind -> checks.
//
// Input: records of
//   h          bits 0..3 frame length (9..15 are invalid on purpose),
//              bits 4..5 clock step: +0, +1, +50, +150 ms (past the timeout),
//              bit 6     the identifier follows as 4 bytes little-endian,
//              bit 7     call expire() before this frame
//   [id]       otherwise one byte: kind = bits 0..3 (10..15 unknown),
//              source = 1 + bits 4..5, destination = {0, 3, 4, 127}[bits 6..7]
//   data       min(len, 8) bytes (zeros when the input runs out)
//
// The whole input is also decoded directly as a payload of every kind.
//
// Invariants (a violation traps, so libFuzzer reports it like a crash):
//   - a delivered transfer is at most kMaxTransferPayload bytes;
//   - a message that decodes cleanly encodes again, and that encoding
//     decodes to the same bytes (nanopb and the validators agree);
//   - a delivered payload sent through the TX queue and a fresh reassembler
//     comes back identical (TX and RX agree on the framing);
//   - counters never exceed the frames seen.
#include <cstddef>
#include <cstdint>
#include <cstring>

#include "bus/messages.h"
#include "bus/transfer.h"

namespace {

#define FUZZ_CHECK(cond) \
  do {                   \
    if (!(cond)) {       \
      __builtin_trap();  \
    }                    \
  } while (0)

// A message that decodes cleanly must encode again, to bytes that decode
// and re-encode identically.
void check_reencode(const bus::Message& m) {
  uint8_t once[bus::kMaxTransferPayload];
  size_t n1 = 0U;
  FUZZ_CHECK(bus::encode_message(m, once, sizeof(once), &n1));
  bus::Message again;
  FUZZ_CHECK(bus::decode_message(m.kind, once, n1, &again) == bus::DecodeStatus::kOk);
  uint8_t twice[bus::kMaxTransferPayload];
  size_t n2 = 0U;
  FUZZ_CHECK(bus::encode_message(again, twice, sizeof(twice), &n2));
  FUZZ_CHECK(n1 == n2 && std::memcmp(once, twice, n1) == 0);
}

void check_transfer(const bus::RxTransfer& t, uint32_t raw_id, bus::Reassembler* delivered_by) {
  FUZZ_CHECK(t.size <= bus::kMaxTransferPayload);
  FUZZ_CHECK(t.size == 0U || t.payload != nullptr);
  // Copy out: the payload lives only until the next push.
  uint8_t payload[bus::kMaxTransferPayload];
  if (t.size != 0U) {
    std::memcpy(payload, t.payload, t.size);
  }

  bus::Message m;
  if (bus::decode_transfer(t, &m, delivered_by)) {
    check_reencode(m);
  }

  // Loopback through TX framing and a fresh reassembler.
  static bus::CanFrame storage[bus::kMaxTransferFrames];
  bus::TxQueue q;
  FUZZ_CHECK(q.init(storage, bus::kMaxTransferFrames));
  FUZZ_CHECK(q.push_transfer(raw_id, t.transfer_id, payload, t.size));
  static bus::RxSlot slot[1];
  bus::Reassembler rx;
  bus::RxConfig cfg;
  cfg.promiscuous = true;
  FUZZ_CHECK(rx.init(slot, 1, cfg));
  bus::RxTransfer back;
  int delivered = 0;
  while (const bus::CanFrame* f = q.peek()) {
    if (rx.push(*f, 0U, &back)) {
      ++delivered;
      FUZZ_CHECK(back.size == t.size);
      FUZZ_CHECK(t.size == 0U || std::memcmp(back.payload, payload, t.size) == 0);
    }
    q.pop();
  }
  FUZZ_CHECK(delivered == 1);
  FUZZ_CHECK(rx.counters().dropped() == 0U);
}

void check_counters(const bus::RxCounters& c) {
  FUZZ_CHECK(c.transfers <= c.frames);
  // One frame can end a transfer and be dropped itself (two counts);
  // expire() counts each stalled transfer once, and each started with a frame.
  FUZZ_CHECK(c.dropped() - c.decode_errors - c.range_errors <= 2U * c.frames);
  FUZZ_CHECK(c.decode_errors + c.range_errors <= c.transfers);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  // The whole input as a payload of every kind: multi-frame payloads only
  // reach the decoders through a correct CRC, which mutations rarely keep.
  for (uint8_t k = 0U; k < bus::kKindCount; ++k) {
    bus::Message m;
    if (bus::decode_message(static_cast<bus::Kind>(k), data, size, &m) == bus::DecodeStatus::kOk) {
      check_reencode(m);
    }
  }

  static bus::RxSlot board_slots[3];
  static bus::RxSlot host_slots[8];
  bus::Reassembler board;
  bus::Reassembler host;
  bus::RxConfig board_cfg;
  board_cfg.local_node_id = 3;
  bus::RxConfig host_cfg;
  host_cfg.promiscuous = true;
  FUZZ_CHECK(board.init(board_slots, 3, board_cfg));
  FUZZ_CHECK(host.init(host_slots, 8, host_cfg));

  static const uint8_t kDest[4] = {0U, 3U, 4U, 127U};
  static const uint32_t kStep[4] = {0U, 1U, 50U, 150U};
  uint32_t now = 0xFFFFFF00U;  // wraps early in long inputs
  size_t i = 0U;
  while (i < size) {
    const uint8_t h = data[i++];
    bus::CanFrame f;
    f.len = static_cast<uint8_t>(h & 0x0FU);
    now += kStep[(h >> 4) & 3U];
    if ((h & 0x40U) != 0U) {
      uint32_t raw = 0U;
      for (int k = 0; k < 4; ++k) {
        raw |= static_cast<uint32_t>(i < size ? data[i++] : 0U) << (8 * k);
      }
      f.id = raw;
    } else {
      const uint8_t b = i < size ? data[i++] : 0U;
      const uint8_t kind = b & 0x0FU;
      const uint8_t prio = kind < bus::kKindCount ? bus::default_priority(static_cast<bus::Kind>(kind)) : 0U;
      f.id = (uint32_t{prio} << bus::kPriorityShift) | (uint32_t{kind} << bus::kKindShift) |
             (uint32_t{kDest[(b >> 6) & 3U]} << bus::kDestinationShift) |
             (uint32_t{static_cast<uint8_t>(1U + ((b >> 4) & 3U))} << bus::kSourceShift);
    }
    const uint8_t n = f.len < bus::kMaxFrameData ? f.len : bus::kMaxFrameData;
    for (uint8_t k = 0U; k < n; ++k) {
      f.data[k] = i < size ? data[i++] : 0U;
    }
    if ((h & 0x80U) != 0U) {
      board.expire(now);
      host.expire(now);
    }
    bus::RxTransfer t;
    if (board.push(f, now, &t)) {
      check_transfer(t, f.id, &board);
    }
    if (host.push(f, now, &t)) {
      check_transfer(t, f.id, &host);
    }
  }
  check_counters(board.counters());
  check_counters(host.counters());
  return 0;
}
