"""python-can frames decoded into JSON-ready records with the project's
transfer layer and schema (cbla.bus), and the names records use."""

from __future__ import annotations

import can
from google.protobuf import json_format

import cbla.bus as cbus
from cbla.bus import ids

# Node index on a board -> name, as cbla-sim's steps.csv and summary.json spell it.
NODE_NAMES = ("protocell", "tentacle1", "tentacle2", "tentacle3")


def node_name(index: int) -> str:
    return NODE_NAMES[index] if 0 <= index < len(NODE_NAMES) else f"node{index}"


def mode_name(v) -> str:
    """Engine mode as a short name; the wire carries EngineMode numbers."""
    if isinstance(v, str):
        return v.replace("ENGINE_", "").lower()
    try:
        return cbus.pb.EngineMode.Name(int(v)).replace("ENGINE_", "").lower()
    except ValueError:
        return f"mode{v}"


def message_to_dict(m) -> dict:
    return json_format.MessageToDict(
        m, preserving_proto_field_name=True, always_print_fields_with_no_presence=True, use_integers_for_enums=False
    )


def make_record(kind: ids.Kind, cid: ids.CanId, transfer_id: int, timestamp: float, m) -> dict:
    return {
        "timestamp": timestamp,
        "kind": kind.name.lower(),
        "source": cid.source,
        "destination": cid.destination,
        "priority": cid.priority,
        "transfer_id": transfer_id,
        "message": message_to_dict(m),
    }


class Decoder:
    """python-can frames in, (protobuf message, record) out; every drop is
    counted in self.rx.counters (cbla.bus.RxCounters)."""

    def __init__(self, local_node_id: int = 0):
        self.rx = cbus.Reassembler(local_node_id=local_node_id, promiscuous=True)
        self.not_extended = 0  # standard-id, remote or error frames (not ours)

    def push(self, msg: can.Message):
        if msg.is_error_frame or msg.is_remote_frame or not msg.is_extended_id:
            self.not_extended += 1
            self.rx.counters.frames += 1
            self.rx.counters.malformed += 1
            return None
        now_ms = int(round(float(msg.timestamp) * 1000.0)) & 0xFFFFFFFF
        tr = self.rx.push(cbus.Frame.from_can(msg), now_ms)
        if tr is None:
            return None
        m = cbus.decode_transfer(tr, self.rx.counters)
        if m is None:
            return None
        return m, make_record(tr.id.kind, tr.id, tr.transfer_id, float(msg.timestamp), m)
