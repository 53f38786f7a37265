"""Messages of proto/cbla.proto: kind <-> class, encode, decode, validation.

Encoding uses Google's protobuf runtime; the bytes equal nanopb's (checked by
the shared vectors in proto/vectors/). Validation applies the same rules as
bus::valid() in firmware/lib/bus/src/messages.cpp:

* the bounds of cbla.options (max_count, max_length, int_size), read from
  that file so they cannot drift; nanopb rejects the same on decode;
* the wire contract: IR <= 4095, node < 4, region ids < 31 (255 = none),
  consistent tree links, known enum values in board-sent messages.
Requests (ConfigGet/Set, TelemetryRate, TreeRequest, InstallationGet/Set)
get only the bounds:
a board answers unknown nodes/params with a ConfigReply reason.
"""

from __future__ import annotations

import re
from functools import cache
from pathlib import Path
from typing import Any

from google.protobuf.descriptor import FieldDescriptor
from google.protobuf.message import DecodeError as _PbDecodeError
from google.protobuf.message import Message

from .ids import Kind
from .proto import OPTIONS_FILE, pb
from .transfer import MAX_TRANSFER_PAYLOAD, RxCounters, RxTransfer
from .wire_tables import (
    INPUT_LIMIT,
    IR_MAX_VALUE,
    MAX_NODE_ID,
    MAX_NODES_PER_BOARD,
    MAX_TENTACLES,
    MESSAGE_NAME,
    MIN_NODE_ID,
    NO_REGION_ID,
    PARAM_ROWS,
    REGION_LIMIT,
    WHOLE_BOARD,
)

# The wire contract's limits come from the schema, as the boards' do.
PARAM_ID_MAX = len(PARAM_ROWS)  # ids are 1..PARAM_ID_MAX

# The message each kind carries, as the schema names it (wire_tables.MESSAGE_NAME).
MESSAGE_CLASSES: dict[Kind, type[Message]] = {kind: getattr(pb, name) for kind, name in MESSAGE_NAME.items()}
_KIND_OF = {cls.DESCRIPTOR.full_name: kind for kind, cls in MESSAGE_CLASSES.items()}


class DecodeError(ValueError):
    """Payload is not valid protobuf for its kind, or exceeds a nanopb bound."""


class RangeError(ValueError):
    """Message decodes but breaks the wire contract."""


def kind_of(msg: Message) -> Kind:
    return _KIND_OF[msg.DESCRIPTOR.full_name]


# ------------------------------------------------------- cbla.options bounds

_INT_MAX = {"IS_8": 0xFF, "IS_16": 0xFFFF, "IS_32": 0xFFFFFFFF, "IS_64": 0xFFFFFFFFFFFFFFFF}


@cache
def options_bounds(path: Path = OPTIONS_FILE) -> dict[str, dict[str, int | str]]:
    """{'cbla.Msg.field': {'max_count': 4, 'max_length': 48, 'int_size': 'IS_8'}} from cbla.options."""
    out: dict[str, dict[str, int | str]] = {}
    for line in Path(path).read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        name, *opts = line.split()
        if "*" in name:
            continue  # a pattern (the file-wide `cbla.* type:FT_STATIC`), not a field's bound
        entry = out.setdefault(name, {})
        for opt in opts:
            m = re.fullmatch(r"(\w+):(\S+)", opt)
            if not m:
                raise ValueError(f"{path}: cannot parse option {opt!r}")
            key, value = m.groups()
            entry[key] = int(value) if value.isdigit() else value
    return out


def _is_repeated(fd: Any) -> bool:
    # protobuf >= 6 has is_repeated and drops label; older versions only label.
    flag = getattr(fd, "is_repeated", None)
    return bool(flag) if flag is not None else getattr(fd, "label", None) == FieldDescriptor.LABEL_REPEATED


def _check_bounds(msg: Message) -> None:
    bounds = options_bounds()
    for fd in msg.DESCRIPTOR.fields:
        b = bounds.get(fd.full_name, {})
        value = getattr(msg, fd.name)
        repeated = _is_repeated(fd)
        items = list(value) if repeated else [value]
        if repeated:
            if "max_count" not in b:
                raise DecodeError(f"{fd.full_name} has no max_count in cbla.options")
            if len(items) > int(b["max_count"]):
                raise DecodeError(f"{fd.full_name}: {len(items)} entries > max_count {b['max_count']}")
        if fd.type == FieldDescriptor.TYPE_STRING:
            if "max_length" not in b:
                raise DecodeError(f"{fd.full_name} has no max_length in cbla.options")
            for s in items:
                if len(s.encode("utf-8")) > int(b["max_length"]):
                    raise DecodeError(f"{fd.full_name}: longer than {b['max_length']} bytes")
        if "int_size" in b:
            limit = _INT_MAX[str(b["int_size"])]
            for v in items:
                if v > limit:
                    raise DecodeError(f"{fd.full_name}: {v} does not fit {b['int_size']}")
        if fd.type == FieldDescriptor.TYPE_MESSAGE:
            for sub in items:
                _check_bounds(sub)


# ------------------------------------------------------------ wire contract


def _region_id_ok(v: int) -> bool:
    return v < REGION_LIMIT


def _region_link_ok(v: int) -> bool:
    return v < REGION_LIMIT or v == NO_REGION_ID


def _enum_known(enum_type, v: int) -> bool:
    return v in enum_type.values_by_number


def _contract_errors(msg: Any) -> str | None:
    # Any: the message classes are built at run time from proto/cbla.proto, so
    # their fields are unknown to a type checker.
    kind = kind_of(msg)
    if kind is Kind.IR_SHARE:
        if msg.value > IR_MAX_VALUE:
            return f"IR value {msg.value} > {IR_MAX_VALUE}"
    elif kind is Kind.HEARTBEAT:
        for v in msg.engine_mode:
            if not _enum_known(pb.EngineMode.DESCRIPTOR, v):
                return f"unknown engine mode {v}"
    elif kind is Kind.STEP_TELEMETRY:
        if msg.node >= MAX_NODES_PER_BOARD:
            return f"node {msg.node} >= {MAX_NODES_PER_BOARD}"
        if len(msg.s_pred) not in (0, len(msg.s)):
            return "s_pred must be empty or as long as s"
        if not _region_id_ok(msg.region) or msg.region_count > REGION_LIMIT:
            return "region id/count out of range"
    elif kind is Kind.CONFIG_REPLY:
        if not _enum_known(pb.ReasonCode.DESCRIPTOR, msg.reason):
            return f"unknown reason {msg.reason}"
        if msg.accepted != (msg.reason == pb.REASON_OK):
            return "accepted must equal (reason == REASON_OK)"
        for pv in msg.values:
            if not 1 <= pv.id <= PARAM_ID_MAX:
                return f"reply carries unknown param {pv.id}"
    elif kind is Kind.TREE_REGION:
        m = msg
        if (
            m.node >= MAX_NODES_PER_BOARD
            or not 1 <= m.region_count <= REGION_LIMIT
            or m.region_index >= m.region_count
            or not _region_id_ok(m.region_id)
            or not _region_link_ok(m.parent)
            or m.parent == m.region_id
        ):
            return "tree region header out of range"
        no_children = m.left == NO_REGION_ID and m.right == NO_REGION_ID
        if m.is_leaf:
            if not no_children:
                return "a leaf has no children"
        elif not (
            _region_id_ok(m.left)
            and _region_id_ok(m.right)
            and m.left != m.right
            and m.region_id not in (m.left, m.right)
            and m.split_dim < INPUT_LIMIT
            and len(m.coefficients) == 0
        ):
            return "inner region needs two distinct children, a split dim < 8 and no coefficients"
    elif kind is Kind.INSTALLATION_REPLY:
        if not _enum_known(pb.ReasonCode.DESCRIPTOR, msg.reason):
            return f"unknown reason {msg.reason}"
        if msg.accepted != (msg.reason == pb.REASON_OK):
            return "accepted must equal (reason == REASON_OK)"
        if not MIN_NODE_ID <= msg.board_id <= MAX_NODE_ID or msg.tentacles > MAX_TENTACLES:
            return "stored board id or tentacles out of range"
        if any(not MIN_NODE_ID <= n <= MAX_NODE_ID for n in msg.neighbours):
            return "neighbour id out of range"
    elif kind is Kind.FAULT_REPORT:
        if not (msg.node < MAX_NODES_PER_BOARD or msg.node == WHOLE_BOARD):
            return f"fault node {msg.node}"
        if not 1 <= msg.code <= max(pb.FaultCode.DESCRIPTOR.values_by_number):
            return f"unknown fault code {msg.code}"
    return None


def validate(msg: Message) -> None:
    """Raises DecodeError (nanopb bound) or RangeError (wire contract)."""
    _check_bounds(msg)
    err = _contract_errors(msg)
    if err:
        raise RangeError(f"{msg.DESCRIPTOR.name}: {err}")


def is_valid(msg: Message) -> bool:
    try:
        validate(msg)
    except ValueError:
        return False
    return True


# ----------------------------------------------------------- encode/decode


def encode(msg: Message) -> bytes:
    """Payload bytes of a message; raises ValueError when it breaks a bound."""
    validate(msg)
    data = msg.SerializeToString(deterministic=True)
    if len(data) > MAX_TRANSFER_PAYLOAD:
        raise ValueError(f"{msg.DESCRIPTOR.name} encodes to {len(data)} bytes > {MAX_TRANSFER_PAYLOAD}")
    return data


def decode(kind: Kind, payload: bytes) -> Message:
    """Message of `kind` from payload bytes; raises DecodeError / RangeError."""
    msg = MESSAGE_CLASSES[Kind(kind)]()
    try:
        msg.ParseFromString(bytes(payload))
    except _PbDecodeError as e:
        raise DecodeError(f"{msg.DESCRIPTOR.name}: {e}") from None
    msg.DiscardUnknownFields()  # nanopb skips them too; keeps re-encoding identical
    validate(msg)
    return msg


def decode_transfer(t: RxTransfer, counters: RxCounters | None = None) -> Message | None:
    """Decodes a reassembled transfer; counts failures like bus::decode_transfer."""
    try:
        return decode(t.id.kind, t.payload)
    except RangeError:
        if counters is not None:
            counters.range_errors += 1
    except DecodeError:
        if counters is not None:
            counters.decode_errors += 1
    return None
