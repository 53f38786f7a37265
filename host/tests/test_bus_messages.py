"""Messages: round trips, the bounds of cbla.options and the wire contract."""

from __future__ import annotations

import pytest
from google.protobuf.descriptor import FieldDescriptor

from cbla.bus import (
    MAX_TRANSFER_PAYLOAD,
    MESSAGE_CLASSES,
    DecodeError,
    Kind,
    RangeError,
    decode,
    encode,
    options_bounds,
    pb,
)
from cbla.bus.messages import PARAM_ID_MAX, _is_repeated
from cbla.bus.proto import GEN_DIR, PROTO_DIR, generate
from cbla.bus.vectors import VECTOR_DIR

REPO = PROTO_DIR.parent


def full_leaf(**kw):
    base = dict(
        dump_id=65535,
        node=3,
        region_index=30,
        region_count=31,
        region_id=30,
        parent=29,
        left=255,
        right=255,
        split_dim=7,
        split_value=-1e30,
        exemplar_count=4096,
        mean_error=1e30,
        action_value=-3.5,
        tau1=1e9,
        is_leaf=True,
        coefficients=[-1e30 + i for i in range(54)],
    )
    base.update(kw)
    return pb.TreeRegion(**base)


EXAMPLES = [
    pb.IrShare(value=4095, seq=255),
    pb.ActivityShare(value=255, seq=255),
    pb.Heartbeat(
        uptime_s=2**32 - 1,
        engine_mode=[2, 1, 0, 2],
        step_overruns=1,
        rx_dropped=2,
        crc_errors=3,
        toggle_errors=4,
        timeouts=5,
        tx_overflow=6,
        config_version=7,
        max_step_time_us=8,
        fault_flags=32,
    ),
    pb.StepTelemetry(
        node=3,
        step=2**32 - 1,
        t_ms=5,
        s=[1.5] * 6,
        m=[0.25, 255],
        s_pred=[2.5] * 6,
        error=1,
        mean_error=2,
        reward=-0.5,
        action_value=3,
        best_action_value=4,
        epsilon=0.75,
        region=30,
        region_count=31,
        idle=True,
        split=True,
    ),
    pb.ConfigGet(node=2),
    pb.ConfigSet(node=1, values=[pb.ParamValue(id=i + 1, value=i * 0.5) for i in range(20)]),
    pb.TelemetryRate(node=255, decimation=65535),
    pb.ConfigReply(
        node=3,
        accepted=False,
        reason=pb.REASON_STORAGE_ERROR,
        param=pb.PARAM_IDLE_WINDOW,
        reason_text="x" * 48,
        config_version=99,
        values=[pb.ParamValue(id=20 - i, value=-1e6) for i in range(20)],
        telemetry_decimation=7,
    ),
    pb.TreeRequest(node=1),
    full_leaf(),
    pb.FaultReport(node=255, code=pb.FAULT_WATCHDOG_RESET, detail=2**32 - 1),
]


@pytest.mark.parametrize("msg", EXAMPLES, ids=lambda m: m.DESCRIPTOR.name)
def test_every_message_round_trips_within_one_transfer(msg):
    data = encode(msg)
    assert len(data) <= MAX_TRANSFER_PAYLOAD
    kind = next(k for k, c in MESSAGE_CLASSES.items() if c is type(msg))
    assert decode(kind, data) == msg


def test_ir_share_always_fits_one_frame():
    assert len(encode(pb.IrShare(value=4095, seq=255))) <= 7
    assert len(encode(pb.ActivityShare(value=255, seq=255))) <= 7


def test_biggest_leaf_fits_with_room():
    assert len(encode(full_leaf())) <= 300


def test_kinds_match_the_schema():
    assert {k.name: int(k) for k in Kind} == {
        n.removeprefix("KIND_"): v.number for n, v in pb.MessageKind.DESCRIPTOR.values_by_name.items()
    }
    assert set(MESSAGE_CLASSES) == set(Kind)


def test_every_repeated_and_string_field_is_bounded_in_the_options():
    bounds = options_bounds()
    for cls in list(MESSAGE_CLASSES.values()) + [pb.ParamValue]:
        for fd in cls.DESCRIPTOR.fields:
            if _is_repeated(fd):
                assert "max_count" in bounds.get(fd.full_name, {}), fd.full_name
            if fd.type in (FieldDescriptor.TYPE_STRING, FieldDescriptor.TYPE_BYTES):
                assert "max_length" in bounds.get(fd.full_name, {}) or "max_size" in bounds.get(fd.full_name, {})
    for name in bounds:  # no stale option lines
        msg, field = name.removeprefix("cbla.").split(".")
        assert field in getattr(pb, msg).DESCRIPTOR.fields_by_name, name


@pytest.mark.parametrize(
    "msg",
    [
        pb.IrShare(value=4096),
        pb.StepTelemetry(node=4),
        pb.StepTelemetry(s=[1, 2], s_pred=[1]),
        pb.StepTelemetry(region=31),
        pb.ConfigReply(accepted=False),
        pb.ConfigReply(accepted=True, values=[pb.ParamValue(id=PARAM_ID_MAX + 1, value=1)]),
        pb.ConfigReply(accepted=False, reason=max(pb.ReasonCode.values()) + 1),
        full_leaf(left=3),
        full_leaf(is_leaf=False, left=1, right=2),
        full_leaf(is_leaf=False, left=1, right=1, coefficients=[]),
        full_leaf(is_leaf=False, left=1, right=2, coefficients=[], split_dim=8),
        full_leaf(region_index=31),
        full_leaf(parent=30),
        full_leaf(region_count=0, region_index=0),
        pb.FaultReport(code=pb.FAULT_NONE),
        pb.FaultReport(code=pb.FAULT_BUS_OFF, node=4),
        pb.Heartbeat(engine_mode=[3]),
    ],
    ids=lambda m: m.DESCRIPTOR.name,
)
def test_out_of_contract_values_are_refused(msg):
    with pytest.raises(RangeError):
        encode(msg)
    data = msg.SerializeToString()
    kind = next(k for k, c in MESSAGE_CLASSES.items() if c is type(msg))
    with pytest.raises(RangeError):
        decode(kind, data)


@pytest.mark.parametrize(
    "kind,data",
    [
        (Kind.IR_SHARE, bytes.fromhex("08f0a204")),  # 70000 overflows uint16 (IS_16)
        (Kind.IR_SHARE, bytes.fromhex("0888")),  # truncated varint
        (Kind.ACTIVITY_SHARE, bytes.fromhex("088002")),  # activity 256 overflows uint8 (IS_8)
        (Kind.HEARTBEAT, bytes.fromhex("12050101010101")),  # 5 modes > max_count 4
        (Kind.CONFIG_REPLY, bytes([0x2A, 49]) + b"a" * 49),  # 49 > max_length 48
        (Kind.CONFIG_REPLY, bytes.fromhex("2a02c328")),  # invalid UTF-8
        (Kind.STEP_TELEMETRY, bytes.fromhex("08ac02")),  # node 300 overflows uint8
    ],
)
def test_what_nanopb_cannot_decode_is_a_decode_error(kind, data):
    with pytest.raises(DecodeError):
        decode(kind, data)


def test_decode_tolerates_unknown_fields():
    assert decode(Kind.IR_SHARE, bytes.fromhex("0805f80107")) == pb.IrShare(value=5)


def test_generated_modules_are_rebuilt_when_a_proto_is_newer():
    targets = generate()
    assert [t.name for t in targets] == ["cbla_tables_pb2.py", "cbla_pb2.py"]
    assert all(t.parent == GEN_DIR and t.exists() for t in targets)
    import os

    old = (PROTO_DIR / "cbla_tables.proto").stat().st_mtime - 10
    os.utime(targets[0], (old, old))  # older than the schema it came from
    before = targets[0].stat().st_mtime
    generate()
    assert targets[0].stat().st_mtime > before
    assert VECTOR_DIR.is_dir()
