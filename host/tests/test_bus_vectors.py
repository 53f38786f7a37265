"""The shared vectors of proto/vectors/ with Google's protobuf runtime; the
C++ suite test_bus_vectors checks the same files with nanopb."""

from __future__ import annotations

import pytest

from cbla.bus import Reassembler, decode_transfer, kind_of, parse_id, pb
from cbla.bus.vectors import VECTOR_DIR, load_all, main, parse, rewrite

VECTORS = load_all()


def test_vectors_cover_the_required_messages():
    names = {v.message for v in VECTORS}
    assert {"IrShare", "StepTelemetry", "TreeRegion", "ConfigSet", "ConfigReply", "Heartbeat"} <= names
    assert len(VECTORS) >= 10
    assert sum(len(v.frames) > 1 for v in VECTORS) >= 4


@pytest.mark.parametrize("vec", VECTORS, ids=lambda v: v.path.stem)
def test_protobuf_encodes_the_listed_payload_and_frames(vec):
    payload, frames = vec.expected()
    assert payload.hex() == vec.payload.hex()
    assert [str(f) for f in frames] == [str(f) for f in vec.frames]


@pytest.mark.parametrize("vec", VECTORS, ids=lambda v: v.path.stem)
def test_listed_frames_reassemble_and_decode(vec):
    rx = Reassembler(local_node_id=vec.destination)
    done = [t for i, f in enumerate(vec.frames) if (t := rx.push(f, i)) is not None]
    assert len(done) == 1
    t = done[0]
    assert t.payload == vec.payload
    assert (t.id.source, t.id.destination, t.transfer_id) == (vec.source, vec.destination, vec.transfer_id)
    msg = decode_transfer(t, rx.counters)
    assert msg == vec.build()
    assert rx.counters.dropped == 0


def test_ir_share_vector_matches_the_hand_computation():
    # value 2748 = 0xabc -> varint bc 15; seq 17; tail start|end|toggle|3; id 5 << 6.
    v = parse(VECTOR_DIR / "ir_share.vec")
    assert v.payload == bytes.fromhex("08bc151011")
    assert [(f.id, f.data) for f in v.frames] == [(0x140, bytes.fromhex("08bc151011e3"))]


def test_ir_share_outranks_everything_in_the_vectors():
    ir = [f.id for v in VECTORS if v.message == "IrShare" for f in v.frames]
    other = [f.id for v in VECTORS if v.message != "IrShare" for f in v.frames]
    assert max(ir) < min(other)
    for v in VECTORS:
        assert parse_id(v.frames[0].id).kind == kind_of(v.build())


def test_the_checker_notices_a_stale_vector(tmp_path):
    src = VECTOR_DIR / "config_set.vec"
    stale = tmp_path / "config_set.vec"
    stale.write_text(src.read_text().replace("field node 1", "field node 2"))
    assert main(["--dir", str(tmp_path)]) == 1
    stale.write_text(rewrite(parse(stale)))
    assert main(["--dir", str(tmp_path)]) == 0
    assert main([]) == 0  # the checked-in files are current


def test_vector_strings_keep_hash_signs(tmp_path):
    p = tmp_path / "x.vec"
    p.write_text(
        "message ConfigReply\nsource 3\ndestination 127\nfield accepted true\n"
        'field reason_text "set #3 ok"   # comment\n'
    )
    assert parse(p).build() == pb.ConfigReply(accepted=True, reason_text="set #3 ok")
