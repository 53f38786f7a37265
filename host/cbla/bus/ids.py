"""29-bit CAN identifier layout (proto/README.md), as bus/can_id.h.

bit 28..26  priority     0 = highest; IrShare alone uses 0
bit 25..20  kind         Kind (= cbla.MessageKind)
bit 19..13  destination  board id of a request/reply, 0 = broadcast
bit 12..6   source       board id 1..127 of the sender
bit  5..0   reserved     0
"""

from __future__ import annotations

from dataclasses import dataclass

# Kind, Addressing and each kind's default priority and addressing are
# generated from proto/cbla.proto (tools/gen_wire_tables.py).
# So are the field layout and the node id range (wire_tables' constants).
from .wire_tables import (
    ADDRESSING,
    BROADCAST_ID,
    DEFAULT_PRIORITY,
    DESTINATION_SHIFT,
    EXTENDED_ID_MASK,
    KIND_MASK,
    KIND_SHIFT,
    MAX_NODE_ID,
    MAX_PRIORITY,
    MIN_NODE_ID,
    NODE_MASK,
    PRIORITY_MASK,
    PRIORITY_SHIFT,
    RESERVED_MASK,
    SOURCE_SHIFT,
    Addressing,
    Kind,
)


class IdError(ValueError):
    """An identifier that breaks the layout rules; .reason names the rule."""

    def __init__(self, reason: str, detail: str):
        super().__init__(f"{reason}: {detail}")
        self.reason = reason


@dataclass(frozen=True)
class CanId:
    priority: int
    kind: Kind
    destination: int
    source: int

    def check(self) -> None:
        if not 0 <= self.priority <= MAX_PRIORITY:
            raise IdError("bad_priority", f"priority {self.priority}")
        if not MIN_NODE_ID <= self.source <= MAX_NODE_ID:
            raise IdError("bad_source", f"source {self.source}")
        if not 0 <= self.destination <= MAX_NODE_ID:
            raise IdError("bad_destination", f"destination {self.destination}")
        mode = ADDRESSING[self.kind]
        if mode is Addressing.BROADCAST and self.destination != BROADCAST_ID:
            raise IdError("bad_destination", f"{self.kind.name} is broadcast, destination {self.destination}")
        if mode is Addressing.REPLY and self.destination == BROADCAST_ID:
            raise IdError("bad_destination", f"{self.kind.name} is a reply and needs a destination")

    @property
    def raw(self) -> int:
        self.check()
        return (
            self.priority << PRIORITY_SHIFT
            | int(self.kind) << KIND_SHIFT
            | self.destination << DESTINATION_SHIFT
            | self.source << SOURCE_SHIFT
        )


def make_id(kind: Kind, source: int, destination: int = BROADCAST_ID, priority: int | None = None) -> int:
    """Identifier for `kind` from `source`; the kind's default priority unless given."""
    kind = Kind(kind)
    if priority is None:
        priority = DEFAULT_PRIORITY[kind]
    return CanId(priority, kind, destination, source).raw


def parse_id(raw: int) -> CanId:
    """Splits and checks a received identifier; raises IdError."""
    if raw & ~EXTENDED_ID_MASK or raw & RESERVED_MASK:
        raise IdError("reserved_bits", f"0x{raw:08x}")
    kind_no = (raw >> KIND_SHIFT) & KIND_MASK
    try:
        kind = Kind(kind_no)
    except ValueError:
        raise IdError("unknown_kind", f"kind {kind_no}") from None
    cid = CanId(
        priority=(raw >> PRIORITY_SHIFT) & PRIORITY_MASK,
        kind=kind,
        destination=(raw >> DESTINATION_SHIFT) & NODE_MASK,
        source=(raw >> SOURCE_SHIFT) & NODE_MASK,
    )
    cid.check()
    return cid


def transfer_key(raw: int) -> int:
    """Identifier without the priority: what a reassembly slot is keyed by."""
    return raw & ((1 << PRIORITY_SHIFT) - 1)
