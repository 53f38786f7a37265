"""Transfer layer, byte-compatible with bus/transfer.h.

Tail byte (last data byte of every frame): bit 7 start, bit 6 end, bit 5
toggle, bits 4..0 transfer id. Up to 7 payload bytes = one frame. Longer
payloads get a big-endian CRC-16/CCITT-FALSE appended and are cut into
7-byte pieces; all frames but the last carry 8 bytes; toggle starts at 1.

The Reassembler follows the same state machine as the C++ one, so the two
count the same events in the same counters; the receive-side vectors
(proto/vectors/rx/*.rxvec) are the specification both pass.
"""

from __future__ import annotations

import heapq
import itertools
from dataclasses import dataclass, field, fields
from enum import Enum

from .crc import CRC_INITIAL, crc16
from .ids import (
    BROADCAST_ID,
    DEFAULT_PRIORITY,
    MAX_NODE_ID,
    MIN_NODE_ID,
    CanId,
    IdError,
    Kind,
    make_id,
    parse_id,
    transfer_key,
)
from .wire_tables import (
    CRC_SIZE,
    DEFAULT_TRANSFER_TIMEOUT_MS,
    MAX_FRAME_DATA,
    MAX_TRANSFER_PAYLOAD,
    TAIL_END,
    TAIL_START,
    TAIL_TOGGLE,
    TRANSFER_ID_MASK,
)

FRAME_PAYLOAD = MAX_FRAME_DATA - 1
MAX_TRANSFER_FRAMES = (MAX_TRANSFER_PAYLOAD + CRC_SIZE + FRAME_PAYLOAD - 1) // FRAME_PAYLOAD
_U32 = 0xFFFFFFFF


@dataclass(frozen=True)
class Frame:
    """One CAN 2.0B frame: 29-bit id, 0..8 data bytes."""

    id: int
    data: bytes

    def valid(self) -> bool:
        return 0 <= self.id <= 0x1FFFFFFF and len(self.data) <= MAX_FRAME_DATA

    @classmethod
    def from_can(cls, msg) -> Frame:
        """From a python-can Message (extended id expected)."""
        return cls(int(msg.arbitration_id), bytes(msg.data[: msg.dlc]))

    def to_can(self, **kwargs):
        import can

        return can.Message(arbitration_id=self.id, is_extended_id=True, data=self.data, **kwargs)

    def __str__(self) -> str:
        return f"{self.id:08x}#{self.data.hex()}"


def make_tail(start: bool, end: bool, toggle: bool, transfer_id: int) -> int:
    return (
        (TAIL_START if start else 0)
        | (TAIL_END if end else 0)
        | (TAIL_TOGGLE if toggle else 0)
        | (transfer_id & TRANSFER_ID_MASK)
    )


def frames_for_payload(size: int) -> int:
    if size > MAX_TRANSFER_PAYLOAD:
        return 0
    if size <= FRAME_PAYLOAD:
        return 1
    return (size + CRC_SIZE + FRAME_PAYLOAD - 1) // FRAME_PAYLOAD


def split_transfer(can_id: int, transfer_id: int, payload: bytes) -> list[Frame]:
    """The frames of one transfer, in sending order."""
    payload = bytes(payload)
    if len(payload) > MAX_TRANSFER_PAYLOAD:
        raise ValueError(f"payload of {len(payload)} bytes exceeds {MAX_TRANSFER_PAYLOAD}")
    tid = transfer_id & TRANSFER_ID_MASK
    if len(payload) <= FRAME_PAYLOAD:
        return [Frame(can_id, payload + bytes([make_tail(True, True, True, tid)]))]
    crc = crc16(payload)
    body = payload + bytes([crc >> 8, crc & 0xFF])
    pieces = [body[i : i + FRAME_PAYLOAD] for i in range(0, len(body), FRAME_PAYLOAD)]
    out = []
    for k, piece in enumerate(pieces):
        tail = make_tail(k == 0, k == len(pieces) - 1, k % 2 == 0, tid)
        out.append(Frame(can_id, piece + bytes([tail])))
    return out


# ------------------------------------------------------------------ transmit


@dataclass
class TxCounters:
    transfers: int = 0
    frames: int = 0
    overflow: int = 0
    invalid: int = 0


class TxQueue:
    """Bounded frame queue: lowest CAN id first, FIFO among equal ids; a
    transfer is queued whole or not at all (then counted in overflow)."""

    def __init__(self, capacity: int):
        if capacity <= 0:
            raise ValueError("capacity must be positive")
        self.capacity = capacity
        self.counters = TxCounters()
        self._heap: list[tuple[int, int, Frame]] = []
        self._seq = itertools.count()

    def __len__(self) -> int:
        return len(self._heap)

    def push_transfer(self, can_id: int, transfer_id: int, payload: bytes) -> bool:
        if not 0 <= can_id <= 0x1FFFFFFF or len(payload) > MAX_TRANSFER_PAYLOAD:
            self.counters.invalid += 1
            return False
        frames = split_transfer(can_id, transfer_id, payload)
        if len(frames) > self.capacity - len(self._heap):
            self.counters.overflow += 1
            return False
        for f in frames:
            heapq.heappush(self._heap, (f.id, next(self._seq), f))
        self.counters.transfers += 1
        self.counters.frames += len(frames)
        return True

    def peek(self) -> Frame | None:
        return self._heap[0][2] if self._heap else None

    def pop(self) -> Frame | None:
        return heapq.heappop(self._heap)[2] if self._heap else None


class Sender:
    """One node's sending side: its id and a rolling transfer id per kind."""

    def __init__(self, queue: TxQueue, local_node_id: int):
        if not MIN_NODE_ID <= local_node_id <= MAX_NODE_ID:
            raise ValueError(f"node id {local_node_id} outside 1..127")
        self.queue = queue
        self.local_node_id = local_node_id
        self._next = {k: 0 for k in Kind}

    def next_transfer_id(self, kind: Kind) -> int:
        return self._next[Kind(kind)]

    def send(self, kind: Kind, destination: int, payload: bytes) -> bool:
        kind = Kind(kind)
        try:
            can_id = make_id(kind, self.local_node_id, destination, DEFAULT_PRIORITY[kind])
        except IdError:
            self.queue.counters.invalid += 1
            return False
        if not self.queue.push_transfer(can_id, self._next[kind], payload):
            return False
        self._next[kind] = (self._next[kind] + 1) & TRANSFER_ID_MASK
        return True


# ------------------------------------------------------------------- receive


@dataclass
class RxCounters:
    frames: int = 0
    transfers: int = 0
    ignored: int = 0
    discarded: int = 0
    malformed: int = 0
    missing_start: int = 0
    toggle_errors: int = 0
    duplicates: int = 0
    crc_errors: int = 0
    oversize: int = 0
    timeouts: int = 0
    no_free_slot: int = 0
    interrupted: int = 0
    decode_errors: int = 0
    range_errors: int = 0

    _NOT_DROPS = ("frames", "transfers", "ignored", "discarded")

    @property
    def dropped(self) -> int:
        return sum(getattr(self, f.name) for f in fields(self) if f.name not in self._NOT_DROPS)

    def as_dict(self) -> dict[str, int]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True)
class RxTransfer:
    id: CanId
    transfer_id: int
    timestamp_ms: int
    payload: bytes


class _State(Enum):
    ACTIVE = 1
    DISCARD = 2
    DONE = 3


@dataclass
class _Slot:
    state: _State
    transfer_id: int
    last_ms: int
    first_ms: int = 0
    toggle: bool = True
    last: bytes = b""
    buf: bytearray = field(default_factory=bytearray)


class Reassembler:
    """Rebuilds transfers from frames of many senders.

    local_node_id / promiscuous: frames addressed to another board are
    ignored unless promiscuous (host logger). max_slots bounds concurrent
    multi-frame transfers (None = one per (kind, destination, source), at
    most 10 * 128 * 127). Timestamps are the caller's milliseconds.
    """

    def __init__(
        self,
        local_node_id: int = 0,
        promiscuous: bool = False,
        timeout_ms: int = DEFAULT_TRANSFER_TIMEOUT_MS,
        max_slots: int | None = None,
    ):
        if not 0 <= local_node_id <= MAX_NODE_ID or timeout_ms <= 0 or (max_slots is not None and max_slots < 1):
            raise ValueError("bad reassembler configuration")
        self.local_node_id = local_node_id
        self.promiscuous = promiscuous
        self.timeout_ms = timeout_ms
        self.max_slots = max_slots
        self.counters = RxCounters()
        self._slots: dict[int, _Slot] = {}

    def _expired(self, s: _Slot, now_ms: int) -> bool:
        return ((now_ms - s.last_ms) & _U32) > self.timeout_ms

    def _allocate(self, now_ms: int) -> bool:
        if self.max_slots is None or len(self._slots) < self.max_slots:
            return True
        # None free: a live transfer keeps its slot; of the expired slots and
        # those of finished transfers, take the one idle longest, between
        # equals the higher key (proto/README.md), whatever the dict's order.
        candidates = [
            ((now_ms - s.last_ms) & _U32, k)
            for k, s in self._slots.items()
            if s.state is _State.DONE or self._expired(s, now_ms)
        ]
        if not candidates:
            return False
        _, key = max(candidates)
        if self._slots.pop(key).state is _State.ACTIVE:
            self.counters.timeouts += 1
        return True

    def expire(self, now_ms: int) -> None:
        for k, s in list(self._slots.items()):
            if self._expired(s, now_ms):
                if s.state is _State.ACTIVE:
                    self.counters.timeouts += 1
                del self._slots[k]

    def push(self, frame: Frame, now_ms: int) -> RxTransfer | None:
        c = self.counters
        c.frames += 1
        data = bytes(frame.data)
        if not frame.valid() or not data:
            c.malformed += 1
            return None
        try:
            cid = parse_id(frame.id)
        except IdError:
            c.malformed += 1
            return None
        if not self.promiscuous and cid.destination not in (BROADCAST_ID, self.local_node_id):
            c.ignored += 1
            return None
        tail = data[-1]
        start, end = bool(tail & TAIL_START), bool(tail & TAIL_END)
        toggle = bool(tail & TAIL_TOGGLE)
        tid = tail & TRANSFER_ID_MASK
        key = transfer_key(frame.id)
        if start and end:
            if not toggle:
                c.toggle_errors += 1
                return None
            s = self._slots.pop(key, None)
            if s is not None and s.state is _State.ACTIVE:
                if self._expired(s, now_ms):
                    c.timeouts += 1
                else:
                    c.interrupted += 1
            c.transfers += 1
            return RxTransfer(cid, tid, now_ms, data[:-1])
        if start:
            self._start(data, key, tid, toggle, now_ms)
            return None
        return self._resume(data, key, cid, tid, toggle, end, now_ms)

    def _discard(self, key: int, tid: int, now_ms: int) -> None:
        self._slots[key] = _Slot(_State.DISCARD, tid, now_ms)

    def _start(self, data: bytes, key: int, tid: int, toggle: bool, now_ms: int) -> None:
        c = self.counters
        s = self._slots.get(key)
        if s is not None:
            if self._expired(s, now_ms):
                if s.state is _State.ACTIVE:
                    c.timeouts += 1
            elif s.state is _State.ACTIVE and data == s.last:
                c.duplicates += 1
                return
            elif s.state is _State.DISCARD and s.transfer_id == tid:
                c.discarded += 1
                s.last_ms = now_ms
                return
            elif s.state is _State.ACTIVE:
                c.interrupted += 1
        elif not self._allocate(now_ms):
            c.no_free_slot += 1
            return
        if len(data) != MAX_FRAME_DATA:
            c.malformed += 1
            self._discard(key, tid, now_ms)
            return
        if not toggle:
            c.toggle_errors += 1
            self._discard(key, tid, now_ms)
            return
        self._slots[key] = _Slot(
            _State.ACTIVE, tid, now_ms, first_ms=now_ms, toggle=True, last=data, buf=bytearray(data[:-1])
        )

    def _resume(
        self, data: bytes, key: int, cid: CanId, tid: int, toggle: bool, end: bool, now_ms: int
    ) -> RxTransfer | None:
        c = self.counters
        s = self._slots.get(key)
        if s is None:
            c.missing_start += 1
            return None
        if self._expired(s, now_ms):
            if s.state is _State.ACTIVE and s.transfer_id == tid:
                c.timeouts += 1
                self._discard(key, tid, now_ms)
            else:
                c.missing_start += 1
                del self._slots[key]
            return None
        if s.state is _State.DONE:
            if data == s.last:
                c.duplicates += 1
            else:
                c.missing_start += 1
            return None
        if s.state is _State.DISCARD:
            if s.transfer_id == tid:
                c.discarded += 1
                s.last_ms = now_ms
            else:
                c.missing_start += 1
            return None
        if tid != s.transfer_id:
            c.missing_start += 1
            return None
        if data == s.last:
            c.duplicates += 1
            return None
        if toggle == s.toggle:
            c.toggle_errors += 1
            self._discard(key, tid, now_ms)
            return None
        if not end and len(data) != MAX_FRAME_DATA:
            c.malformed += 1
            self._discard(key, tid, now_ms)
            return None
        if len(s.buf) + len(data) - 1 > MAX_TRANSFER_PAYLOAD + CRC_SIZE:
            c.oversize += 1
            self._discard(key, tid, now_ms)
            return None
        s.buf += data[:-1]
        s.toggle = toggle
        s.last = data
        s.last_ms = now_ms
        if not end:
            return None
        s.state = _State.DONE
        if len(s.buf) < CRC_SIZE or crc16(bytes(s.buf), CRC_INITIAL) != 0:
            c.crc_errors += 1
            return None
        c.transfers += 1
        return RxTransfer(cid, tid, s.first_ms, bytes(s.buf[:-CRC_SIZE]))
