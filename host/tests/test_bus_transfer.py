"""Transfer layer on the host: framing, TX queue, reassembly and its counters.
Mirrors test/native/test_bus/test_reassembler.cpp case by case."""
from __future__ import annotations

import random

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
    make_tail,
    message_frames,
    parse_id,
    pb,
    send_message,
    split_transfer,
    transfer_key,
)
from cbla.bus.transfer import TAIL_END, TAIL_START, TAIL_TOGGLE

LOCAL = 3


def pattern(n, seed):
    return bytes((seed + i * 7) & 0xFF for i in range(n))


def frames(kind, source, payload, tid=0, destination=0):
    return split_transfer(make_id(kind, source, destination), tid, payload)


class Rx:
    def __init__(self, **kw):
        kw.setdefault("local_node_id", LOCAL)
        self.rx = Reassembler(**kw)
        self.done = []

    def push(self, f, now):
        t = self.rx.push(f, now)
        if t is not None:
            self.done.append(t)
        return t

    def push_all(self, fs, now):
        for f in fs:
            self.push(f, now)

    @property
    def c(self):
        return self.rx.counters

    def only(self, name, n):
        assert getattr(self.c, name) == n
        assert self.c.dropped - n == 0, self.c.as_dict()


# ------------------------------------------------------------------- ids, CRC

def test_crc_is_ccitt_false():
    assert crc16(b"123456789") == 0x29B1
    assert crc16(b"123456789\x29\xb1") == 0
    assert crc16(b"56789", crc16(b"1234")) == 0x29B1


def test_id_layout_and_rules():
    assert make_id(Kind.STEP_TELEMETRY, 12) == (5 << 26) | (8 << 20) | (12 << 6)
    assert make_id(Kind.CONFIG_SET, 127, 3) == (2 << 26) | (2 << 20) | (3 << 13) | (127 << 6)
    for kind in Kind:
        dst = 0 if kind in (Kind.IR_SHARE, Kind.FAULT_REPORT, Kind.HEARTBEAT, Kind.STEP_TELEMETRY) else 1
        raw = make_id(kind, 1, dst)
        assert parse_id(raw).kind == kind
        if kind != Kind.IR_SHARE:
            assert make_id(Kind.IR_SHARE, 127) < raw
            assert DEFAULT_PRIORITY[kind] > 0
    good = make_id(Kind.HEARTBEAT, 3)
    for bad, reason in [(good | 1, "reserved_bits"), (good | 1 << 29, "reserved_bits"),
                        (good & ~(0x7F << 6), "bad_source"), ((10 << 20) | (3 << 6), "unknown_kind"),
                        (good | 5 << 13, "bad_destination"), ((2 << 26) | (5 << 20) | (3 << 6), "bad_destination")]:
        with pytest.raises(IdError) as e:
            parse_id(bad)
        assert e.value.reason == reason
    assert transfer_key(good) == transfer_key(good ^ (7 << 26))


# ------------------------------------------------------------------ transmit

@pytest.mark.parametrize("size,n", [(0, 1), (7, 1), (8, 2), (12, 2), (13, 3),
                                    (MAX_TRANSFER_PAYLOAD, MAX_TRANSFER_FRAMES)])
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

def test_delivers_single_and_multi_frame():
    r = Rx()
    t = r.push(frames(Kind.IR_SHARE, 5, b"\x08\xbc\x15", tid=3)[0], 10)
    assert (t.id.source, t.transfer_id, t.timestamp_ms) == (5, 3, 10)
    p = pattern(100, 9)
    fs = frames(Kind.STEP_TELEMETRY, 6, p, tid=17)
    results = [r.push(f, 20 + i) for i, f in enumerate(fs)]
    assert all(x is None for x in results[:-1]) and results[-1].payload == p
    assert results[-1].timestamp_ms == 20
    r.push_all(frames(Kind.TREE_REGION, 6, pattern(MAX_TRANSFER_PAYLOAD, 1), destination=LOCAL), 50)
    assert r.done[-1].payload == pattern(MAX_TRANSFER_PAYLOAD, 1)
    assert r.c.dropped == 0


def test_interleaved_transfers_from_several_sources():
    rng = random.Random(42)
    r = Rx()
    for rnd in range(50):
        streams = []
        for kind, src in [(Kind.STEP_TELEMETRY, 1), (Kind.STEP_TELEMETRY, 2), (Kind.HEARTBEAT, 2),
                          (Kind.TREE_REGION, 4)]:
            p = pattern(8 + rng.randrange(200), rng.randrange(256))
            dst = LOCAL if kind == Kind.TREE_REGION else 0
            streams.append([p, list(frames(kind, src, p, tid=rnd, destination=dst))])
        r.done.clear()
        now = rnd * 1000
        while any(s[1] for s in streams):
            s = rng.choice([s for s in streams if s[1]])
            r.push(s[1].pop(0), now)
            now += 1
        assert sorted(t.payload for t in r.done) == sorted(s[0] for s in streams)
    assert r.c.dropped == 0 and r.c.transfers == 200


def test_lost_middle_frame():
    r = Rx()
    a, b = pattern(60, 1), pattern(60, 2)
    fa = frames(Kind.STEP_TELEMETRY, 1, a, 5)
    fb = frames(Kind.STEP_TELEMETRY, 2, b, 5)
    del fa[3]
    for i in range(len(fb)):
        if i < len(fa):
            r.push(fa[i], 1)
        r.push(fb[i], 1)
    assert [t.payload for t in r.done] == [b]
    r.only("toggle_errors", 1)
    assert r.c.discarded == len(fa) - 4
    r.push_all(frames(Kind.STEP_TELEMETRY, 1, a, 6), 2)
    assert r.done[-1].payload == a


def test_two_lost_frames_hit_the_crc():
    r = Rx()
    fa = frames(Kind.STEP_TELEMETRY, 1, pattern(60, 1), 5)
    del fa[2:4]
    r.push_all(fa, 1)
    assert not r.done
    r.only("crc_errors", 1)


def test_duplicates():
    r = Rx()
    a = pattern(30, 4)
    fa = frames(Kind.HEARTBEAT, 8, a, 1)
    r.push_all([fa[0], fa[0], fa[1], fa[2], fa[2], fa[3], fa[4], fa[4]], 5)
    assert [t.payload for t in r.done] == [a]
    r.only("duplicates", 3)


def test_wrong_toggle():
    r = Rx()
    fa = frames(Kind.HEARTBEAT, 8, pattern(30, 4), 1)
    good = frames(Kind.HEARTBEAT, 9, pattern(20, 7), 2)
    fa[2] = Frame(fa[2].id, fa[2].data[:-1] + bytes([fa[2].data[-1] ^ TAIL_TOGGLE]))
    for i, f in enumerate(fa):
        r.push(f, 1)
        if i < len(good):
            r.push(good[i], 1)
    assert [t.id.source for t in r.done] == [9]
    r.only("toggle_errors", 1)
    single = frames(Kind.IR_SHARE, 10, b"\x05")[0]
    r.push(Frame(single.id, single.data[:-1] + bytes([single.data[-1] ^ TAIL_TOGGLE])), 2)
    r.only("toggle_errors", 2)


def test_wrong_crc():
    r = Rx()
    a = pattern(50, 4)
    fa = frames(Kind.STEP_TELEMETRY, 8, a, 1)
    fa[3] = Frame(fa[3].id, fa[3].data[:2] + bytes([fa[3].data[2] ^ 0x10]) + fa[3].data[3:])
    fb = frames(Kind.STEP_TELEMETRY, 8, a, 2)
    last = fb[-1].data
    fb[-1] = Frame(fb[-1].id, last[:-2] + bytes([last[-2] ^ 1]) + last[-1:])
    r.push_all(fa, 1)
    r.push_all(fb, 2)
    r.push_all(frames(Kind.STEP_TELEMETRY, 9, a, 1), 3)
    assert [t.id.source for t in r.done] == [9]
    r.only("crc_errors", 2)


def test_oversize():
    r = Rx()
    cid = make_id(Kind.TREE_REGION, 11, LOCAL)
    fs = [Frame(cid, b"\xee" * 7 + bytes([make_tail(k == 0, k == 59, k % 2 == 0, 4)])) for k in range(60)]
    good = frames(Kind.TREE_REGION, 12, pattern(300, 3), 4, LOCAL)
    for i, f in enumerate(fs):
        r.push(f, 1)
        if i < len(good):
            r.push(good[i], 1)
    assert [t.payload for t in r.done] == [pattern(300, 3)]
    r.only("oversize", 1)
    assert r.c.discarded == 4


def test_timeout_and_expire():
    r = Rx()
    a = pattern(40, 4)
    fa, fb = frames(Kind.STEP_TELEMETRY, 8, a, 1), frames(Kind.STEP_TELEMETRY, 9, a, 1)
    r.push(fa[0], 1000)
    r.push(fa[1], 1100)
    r.push(fb[0], 1150)
    r.push(fa[2], 1201)
    for f in fb[1:]:
        r.push(f, 1160)
    for f in fa[3:]:
        r.push(f, 1202)
    assert [t.id.source for t in r.done] == [9]
    r.only("timeouts", 1)
    assert r.c.discarded == 3

    r = Rx(max_slots=2)
    r.push(fa[0], 0)
    r.push(fb[0], 0)
    r.rx.expire(100)
    assert r.c.timeouts == 0
    r.rx.expire(101)
    r.rx.expire(500)
    assert r.c.timeouts == 2


def test_clock_wrap():
    r = Rx()
    now = 0xFFFFFFF0
    for f in frames(Kind.STEP_TELEMETRY, 8, pattern(40, 4), 1):
        r.push(f, now)
        now = (now + 10) & 0xFFFFFFFF
    assert len(r.done) == 1 and r.c.dropped == 0


def test_missing_start_interrupted_no_slot():
    r = Rx()
    fa = frames(Kind.STEP_TELEMETRY, 8, pattern(40, 4), 1)
    r.push_all(fa[1:], 1)
    r.only("missing_start", len(fa) - 1)

    r = Rx()
    fb = frames(Kind.STEP_TELEMETRY, 8, pattern(45, 5), 2)
    r.push_all(fa[:2], 1)
    r.push_all(fb, 2)
    assert [t.payload for t in r.done] == [pattern(45, 5)]
    r.only("interrupted", 1)

    r = Rx(max_slots=2)
    a = pattern(40, 4)
    f1, f2, f3 = (frames(Kind.STEP_TELEMETRY, s, a) for s in (1, 2, 3))
    for x, y, z in zip(f1, f2, f3, strict=True):
        r.push(x, 1)
        r.push(y, 1)
        r.push(z, 1)
    assert len(r.done) == 2 and r.c.no_free_slot == 1 and r.c.missing_start == len(f3) - 1
    r.push_all(f3, 2)
    assert r.done[-1].id.source == 3


def test_destination_filter_and_malformed():
    r = Rx()
    a = pattern(20, 1)
    r.push_all(frames(Kind.CONFIG_SET, 127, a, 0, 4), 1)
    assert not r.done and r.c.ignored == 4
    r.push_all(frames(Kind.CONFIG_SET, 127, a, 0, LOCAL), 1)
    r.push_all(frames(Kind.CONFIG_SET, 127, a, 1, 0), 1)
    assert len(r.done) == 2
    p = Rx(promiscuous=True)
    p.push_all(frames(Kind.CONFIG_SET, 127, a, 0, 4), 1)
    assert len(p.done) == 1

    r = Rx()
    hb = make_id(Kind.HEARTBEAT, 3)
    r.push(Frame(hb, b""), 1)
    r.push(Frame(hb, bytes(9)), 1)
    r.push(Frame(hb | 1, b"\x00\xe0"), 1)
    r.push(Frame((12 << 20) | (3 << 6), b"\xe0"), 1)
    fa = frames(Kind.HEARTBEAT, 3, pattern(30, 1), 1)
    r.push(Frame(fa[0].id, fa[0].data[:4] + fa[0].data[-1:]), 1)
    fb = frames(Kind.HEARTBEAT, 4, pattern(30, 1), 1)
    fb[1] = Frame(fb[1].id, fb[1].data[:5] + bytes([make_tail(False, False, False, 1)]))
    r.push_all(fb, 1)
    assert not r.done
    r.only("malformed", 6)


def test_message_frames_and_decode_counters():
    fs = message_frames(pb.ConfigGet(node=1), source=127, destination=3, transfer_id=4)
    assert len(fs) == 1 and parse_id(fs[0].id).destination == 3
    from cbla.bus import decode_transfer
    r = Rx()
    t = r.push(fs[0], 0)
    assert decode_transfer(t, r.c) == pb.ConfigGet(node=1)
    bad = frames(Kind.FAULT_REPORT, 3, bytes.fromhex("08051001"))[0]  # node 5
    assert decode_transfer(r.push(bad, 0), r.c) is None and r.c.range_errors == 1
    junk = frames(Kind.FAULT_REPORT, 3, b"\xff\xff\xff")[0]
    assert decode_transfer(r.push(junk, 0), r.c) is None and r.c.decode_errors == 1
    assert r.c.dropped == 2


def test_frame_converts_to_and_from_python_can():
    f = message_frames(pb.IrShare(value=7, seq=1), source=2)[0]
    m = f.to_can()
    assert m.is_extended_id and m.arbitration_id == f.id
    assert Frame.from_can(m) == f
