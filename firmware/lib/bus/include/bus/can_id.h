// 29-bit CAN identifier layout of the sculpture bus (proto/README.md):
//
//   bit 28..26  priority     0 = highest; IrShare alone uses 0
//   bit 25..20  kind         bus::Kind (cbla.MessageKind, bus/wire_kinds.h)
//   bit 19..13  destination  board id of a request/reply, 0 = broadcast
//   bit 12..6   source       board id 1..127 of the sender
//   bit  5..0   reserved     0; frames with other values are dropped
//
// Lower identifiers win arbitration, so the priority field orders traffic and
// IrShare (priority 0, kind 0) beats every other message of every board.
#pragma once
#include <cstdint>

#include "bus/wire_constants.h"
#include "bus/wire_kinds.h"

namespace bus {

// Kind, kKindCount, Addressing and each kind's default priority and
// addressing (kKindRows, bus/wire_kinds.h), and the field shifts and masks,
// kBroadcastId, kMinNodeId, kMaxNodeId and kMaxPriority
// (bus/wire_constants.h) are generated from proto/cbla.proto.

struct CanId {
  uint8_t priority = 0U;  // 0..7
  Kind kind = Kind::kIrShare;
  uint8_t destination = 0U;  // 0..127
  uint8_t source = 0U;       // 1..127
};

enum class IdError : uint8_t {
  kOk = 0,
  kReservedBits,  // reserved bits set, or the value does not fit 29 bits
  kUnknownKind,
  kBadPriority,
  kBadSource,       // 0 or > 127
  kBadDestination,  // > 127, non-zero on a broadcast kind, 0 on a reply kind
};

// Nominal priority of each kind; senders use it, receivers accept any.
uint8_t default_priority(Kind kind);
Addressing addressing(Kind kind);
[[nodiscard]] bool kind_from_number(uint32_t number, Kind* out);

// Checks every field against the rules above.
[[nodiscard]] IdError check_id(const CanId& id);
// Builds the identifier; false (and *out untouched) when check_id fails.
[[nodiscard]] bool make_id(const CanId& id, uint32_t* out);
// Splits and checks a received identifier. On kOk *out is filled.
[[nodiscard]] IdError parse_id(uint32_t raw, CanId* out);

// Identifier without the priority bits: what a reassembly slot is keyed by
// (kind, destination, source), so a transfer keeps its slot whatever its
// priority.
constexpr uint32_t transfer_key(uint32_t raw) { return raw & ((uint32_t{1} << kPriorityShift) - 1U); }

}  // namespace bus
