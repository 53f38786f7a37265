"""Transfer layer on the host: ids, CRC, framing, TX queue, and what the
receive-side vectors (test_bus_rx_vectors.py) cannot express."""

from __future__ import annotations

import pytest

from cbla.bus import (
    DEFAULT_PRIORITY,
    MAX_TRANSFER_FRAMES,
    MAX_TRANSFER_PAYLOAD,
    Frame,
    IdError,
    Kind,
    Reassembler,
    Sender,
    TxQueue,
    crc16,
    make_id,
    message_frames,
    parse_id,
    pb,
    send_message,
    split_transfer,
    transfer_key,
)
from cbla.bus.transfer import TAIL_END, TAIL_START, TAIL_TOGGLE
from cbla.bus.wire_tables import ADDRESSING, Addressing


def pattern(n, seed):
    return bytes((seed + i * 7) & 0xFF for i in range(n))


def frames(kind, source, payload, tid=0, destination=0):
    return split_transfer(make_id(kind, source, destination), tid, payload)


# ------------------------------------------------------------------- ids, CRC


def test_crc_is_ccitt_false():
    assert crc16(b"123456789") == 0x29B1
    assert crc16(b"123456789\x29\xb1") == 0
    assert crc16(b"56789", crc16(b"1234")) == 0x29B1


def test_id_layout_and_rules():
    assert make_id(Kind.STEP_TELEMETRY, 12) == (5 << 26) | (8 << 20) | (12 << 6)
    assert make_id(Kind.CONFIG_SET, 127, 3) == (2 << 26) | (2 << 20) | (3 << 13) | (127 << 6)
    for kind in Kind:
        dst = 0 if ADDRESSING[kind] is Addressing.BROADCAST else 1
        raw = make_id(kind, 1, dst)
        assert parse_id(raw).kind == kind
        if kind != Kind.IR_SHARE:
            assert make_id(Kind.IR_SHARE, 127) < raw
            assert DEFAULT_PRIORITY[kind] > 0
    good = make_id(Kind.HEARTBEAT, 3)
    for bad, reason in [
        (good | 1, "reserved_bits"),
        (good | 1 << 29, "reserved_bits"),
        (good & ~(0x7F << 6), "bad_source"),
        ((len(Kind) << 20) | (3 << 6), "unknown_kind"),
        (good | 5 << 13, "bad_destination"),
        ((2 << 26) | (5 << 20) | (3 << 6), "bad_destination"),
    ]:
        with pytest.raises(IdError) as e:
            parse_id(bad)
        assert e.value.reason == reason
    assert transfer_key(good) == transfer_key(good ^ (7 << 26))


# ------------------------------------------------------------------ transmit


@pytest.mark.parametrize(
    "size,n", [(0, 1), (7, 1), (8, 2), (12, 2), (13, 3), (MAX_TRANSFER_PAYLOAD, MAX_TRANSFER_FRAMES)]
)
def test_split_boundaries(size, n):
    p = pattern(size, 3)
    fs = split_transfer(make_id(Kind.HEARTBEAT, 4), 9, p)
    assert len(fs) == n
    for k, f in enumerate(fs):
        tail = f.data[-1]
        assert bool(tail & TAIL_START) == (k == 0)
        assert bool(tail & TAIL_END) == (k == n - 1)
        assert bool(tail & TAIL_TOGGLE) == (k % 2 == 0)
        if k < n - 1:
            assert len(f.data) == 8
    body = b"".join(f.data[:-1] for f in fs)
    if n == 1:
        assert body == p
    else:
        assert body[:-2] == p and crc16(body) == 0
    with pytest.raises(ValueError):
        split_transfer(0, 0, bytes(MAX_TRANSFER_PAYLOAD + 1))


def test_tx_queue_priority_fifo_and_overflow():
    q = TxQueue(64)
    tele, hb = make_id(Kind.STEP_TELEMETRY, 2), make_id(Kind.HEARTBEAT, 2)
    ir5, ir2 = make_id(Kind.IR_SHARE, 5), make_id(Kind.IR_SHARE, 2)
    assert q.push_transfer(tele, 1, pattern(40, 1))
    assert q.push_transfer(ir5, 0, b"\xa1")
    assert q.push_transfer(hb, 0, pattern(10, 1))
    assert q.push_transfer(ir5, 1, b"\xb2")
    assert q.push_transfer(ir2, 0, b"\xc3")
    assert q.push_transfer(tele, 2, pattern(8, 1))
    out = []
    while q.peek() is not None:
        out.append(q.pop())
    ids = [f.id for f in out]
    assert ids == sorted(ids)
    assert [f.data[0] for f in out[1:3]] == [0xA1, 0xB2]
    assert [f.data[-1] & 0x1F for f in out[5:]] == [1] * 6 + [2] * 2

    q = TxQueue(5)
    assert q.push_transfer(tele, 0, pattern(20, 0))  # 4 frames
    assert not q.push_transfer(tele, 1, pattern(20, 0))
    assert len(q) == 4 and q.counters.overflow == 1
    assert q.push_transfer(ir5, 0, b"\x01")
    assert not q.push_transfer(ir5, 1, b"\x01")
    assert q.counters.overflow == 2 and q.counters.frames == 5


def test_sender_rolls_ids_and_checks_addressing():
    q = TxQueue(8)
    s = Sender(q, 9)
    for i in range(33):
        assert s.send(Kind.IR_SHARE, 0, b"\x01\x02")
        assert q.pop().data[-1] & 0x1F == i % 32
    assert s.next_transfer_id(Kind.IR_SHARE) == 1
    assert not s.send(Kind.HEARTBEAT, 5, b"")
    assert not s.send(Kind.CONFIG_REPLY, 0, b"")
    assert q.counters.invalid == 2
    assert not send_message(s, pb.IrShare(value=5000))
    assert q.counters.invalid == 3
    with pytest.raises(ValueError):
        Sender(q, 0)


# ------------------------------------------------------------------- receive
# What the reassembler makes of frames is stated once for both implementations
# in proto/vectors/rx/*.rxvec (test_bus_rx_vectors.py); here only what those
# cannot express: construction and the host's conveniences.


@pytest.mark.parametrize("kw", [dict(local_node_id=128), dict(local_node_id=-1), dict(timeout_ms=0), dict(max_slots=0)])
def test_reassembler_refuses_a_bad_configuration(kw):
    with pytest.raises(ValueError):
        Reassembler(**kw)


def test_reassembler_slots_are_unbounded_by_default():
    # The host listens to every board: one slot per (kind, destination, source).
    rx = Reassembler(promiscuous=True)
    starts = [frames(Kind.STEP_TELEMETRY, src, pattern(40, src))[0] for src in range(1, 128)]
    for f in starts:
        assert rx.push(f, 0) is None
    assert rx.counters.no_free_slot == 0 and rx.counters.dropped == 0
    rx.expire(101)
    assert rx.counters.timeouts == 127


def test_message_frames_and_decode_counters():
    fs = message_frames(pb.ConfigGet(node=1), source=127, destination=3, transfer_id=4)
    assert len(fs) == 1 and parse_id(fs[0].id).destination == 3
    from cbla.bus import decode_transfer

    rx = Reassembler(local_node_id=3)
    t = rx.push(fs[0], 0)
    assert decode_transfer(t, rx.counters) == pb.ConfigGet(node=1)
    bad = frames(Kind.FAULT_REPORT, 3, bytes.fromhex("08051001"))[0]  # node 5
    assert decode_transfer(rx.push(bad, 0), rx.counters) is None and rx.counters.range_errors == 1
    junk = frames(Kind.FAULT_REPORT, 3, b"\xff\xff\xff")[0]
    assert decode_transfer(rx.push(junk, 0), rx.counters) is None and rx.counters.decode_errors == 1
    assert rx.counters.dropped == 2


def test_frame_converts_to_and_from_python_can():
    f = message_frames(pb.IrShare(value=7, seq=1), source=2)[0]
    m = f.to_can()
    assert m.is_extended_id and m.arbitration_id == f.id
    assert Frame.from_can(m) == f
