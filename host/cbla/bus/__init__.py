"""CBLA bus protocol, host side: identifiers, transfers, messages.

Byte-compatible with firmware/lib/bus (C++/nanopb); proto/README.md is the
specification and proto/vectors/ the shared test vectors.

    from cbla.bus import pb, Kind, Frame, Reassembler, message_frames, decode_transfer
    frames = message_frames(pb.ConfigGet(node=1), source=127, destination=3, transfer_id=0)
    rx = Reassembler(promiscuous=True)
    for f in frames:
        t = rx.push(f, now_ms=0)
    msg = decode_transfer(t, rx.counters)
"""

from __future__ import annotations

from .crc import CRC_INITIAL, crc16
from .ids import (
    ADDRESSING,
    BROADCAST_ID,
    DEFAULT_PRIORITY,
    MAX_NODE_ID,
    MIN_NODE_ID,
    Addressing,
    CanId,
    IdError,
    Kind,
    make_id,
    parse_id,
    transfer_key,
)
from .messages import (
    MESSAGE_CLASSES,
    DecodeError,
    RangeError,
    decode,
    decode_transfer,
    encode,
    is_valid,
    kind_of,
    options_bounds,
    validate,
)
from .proto import pb
from .transfer import (
    DEFAULT_TRANSFER_TIMEOUT_MS,
    FRAME_PAYLOAD,
    MAX_FRAME_DATA,
    MAX_TRANSFER_FRAMES,
    MAX_TRANSFER_PAYLOAD,
    Frame,
    Reassembler,
    RxCounters,
    RxTransfer,
    Sender,
    TxCounters,
    TxQueue,
    frames_for_payload,
    make_tail,
    split_transfer,
)
from .wire_tables import CRC_SIZE


def message_frames(
    msg, source: int, destination: int = BROADCAST_ID, transfer_id: int = 0, priority: int | None = None
) -> list[Frame]:
    """The frames one message becomes when `source` sends it."""
    return split_transfer(make_id(kind_of(msg), source, destination, priority), transfer_id, encode(msg))


def send_message(sender: Sender, msg, destination: int = BROADCAST_ID) -> bool:
    """Encodes and queues `msg`; False when invalid or the queue is full."""
    try:
        payload = encode(msg)
    except ValueError:
        sender.queue.counters.invalid += 1
        return False
    return sender.send(kind_of(msg), destination, payload)


__all__ = [
    # crc
    "CRC_INITIAL",
    "CRC_SIZE",
    "crc16",
    # ids
    "ADDRESSING",
    "BROADCAST_ID",
    "DEFAULT_PRIORITY",
    "MAX_NODE_ID",
    "MIN_NODE_ID",
    "Addressing",
    "CanId",
    "IdError",
    "Kind",
    "make_id",
    "parse_id",
    "transfer_key",
    # messages
    "MESSAGE_CLASSES",
    "DecodeError",
    "RangeError",
    "decode",
    "decode_transfer",
    "encode",
    "is_valid",
    "kind_of",
    "options_bounds",
    "validate",
    # proto
    "pb",
    # transfer
    "DEFAULT_TRANSFER_TIMEOUT_MS",
    "FRAME_PAYLOAD",
    "MAX_FRAME_DATA",
    "MAX_TRANSFER_FRAMES",
    "MAX_TRANSFER_PAYLOAD",
    "Frame",
    "Reassembler",
    "RxCounters",
    "RxTransfer",
    "Sender",
    "TxCounters",
    "TxQueue",
    "frames_for_payload",
    "make_tail",
    "split_transfer",
    # this module
    "message_frames",
    "send_message",
]
