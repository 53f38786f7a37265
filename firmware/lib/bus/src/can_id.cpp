#include "bus/can_id.h"

#include "bus/can_frame.h"

namespace bus {

namespace {

static_assert((kPriorityMask << kPriorityShift | kKindMask << kKindShift | kNodeMask << kDestinationShift |
               kNodeMask << kSourceShift | kReservedMask) == kExtendedIdMask,
              "the fields tile the 29-bit identifier");
static_assert((kPriorityMask << kPriorityShift & kKindMask << kKindShift) == 0U, "fields do not overlap");
static_assert((kKindMask << kKindShift & kNodeMask << kDestinationShift) == 0U, "fields do not overlap");
static_assert((kNodeMask << kDestinationShift & kNodeMask << kSourceShift) == 0U, "fields do not overlap");
static_assert((kNodeMask << kSourceShift & kReservedMask) == 0U, "fields do not overlap");

uint8_t kind_index(Kind k) { return static_cast<uint8_t>(k); }

}  // namespace

bool kind_from_number(uint32_t number, Kind* out) {
  if (number >= kKindCount) {
    return false;
  }
  *out = static_cast<Kind>(number);
  return true;
}

uint8_t default_priority(Kind kind) {
  const uint8_t i = kind_index(kind);
  return i < kKindCount ? kKindRows[i].priority : kMaxPriority;
}

Addressing addressing(Kind kind) {
  const uint8_t i = kind_index(kind);
  return i < kKindCount ? kKindRows[i].addressing : Addressing::kBroadcast;
}

IdError check_id(const CanId& id) {
  if (id.priority > kMaxPriority) {
    return IdError::kBadPriority;
  }
  if (kind_index(id.kind) >= kKindCount) {
    return IdError::kUnknownKind;
  }
  if (id.source < kMinNodeId || id.source > kMaxNodeId) {
    return IdError::kBadSource;
  }
  if (id.destination > kMaxNodeId) {
    return IdError::kBadDestination;
  }
  switch (addressing(id.kind)) {
    case Addressing::kBroadcast:
      if (id.destination != kBroadcastId) {
        return IdError::kBadDestination;
      }
      break;
    case Addressing::kReply:
      if (id.destination == kBroadcastId) {
        return IdError::kBadDestination;
      }
      break;
    case Addressing::kRequest: break;
  }
  return IdError::kOk;
}

bool make_id(const CanId& id, uint32_t* out) {
  if (check_id(id) != IdError::kOk) {
    return false;
  }
  *out = (uint32_t{id.priority} << kPriorityShift) | (uint32_t{kind_index(id.kind)} << kKindShift) |
         (uint32_t{id.destination} << kDestinationShift) | (uint32_t{id.source} << kSourceShift);
  return true;
}

IdError parse_id(uint32_t raw, CanId* out) {
  if ((raw & ~kExtendedIdMask) != 0U || (raw & kReservedMask) != 0U) {
    return IdError::kReservedBits;
  }
  Kind kind = Kind::kIrShare;
  if (!kind_from_number((raw >> kKindShift) & kKindMask, &kind)) {
    return IdError::kUnknownKind;
  }
  CanId id;
  id.priority = static_cast<uint8_t>((raw >> kPriorityShift) & kPriorityMask);
  id.kind = kind;
  id.destination = static_cast<uint8_t>((raw >> kDestinationShift) & kNodeMask);
  id.source = static_cast<uint8_t>((raw >> kSourceShift) & kNodeMask);
  const IdError e = check_id(id);
  if (e == IdError::kOk) {
    *out = id;
  }
  return e;
}

}  // namespace bus
