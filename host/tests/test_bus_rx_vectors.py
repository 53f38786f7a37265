"""Receive-side conformance vectors (proto/vectors/rx/*.rxvec) against the
host's Reassembler; the C++ suite test_bus_vectors runs the same files
against bus::Reassembler. Format: proto/README.md, "Test vectors"."""

from __future__ import annotations

from pathlib import Path

import pytest

from cbla.bus import MESSAGE_CLASSES, Reassembler
from cbla.bus.vectors import RX_COUNTERS, RxVector, main, parse_rx, rx_vector_paths

PATHS = rx_vector_paths()


def run(v: RxVector) -> list[str]:
    """Every difference between what the vector states and what the host's
    reassembler does, as `file:line: ...` messages (empty when it conforms)."""
    rx = Reassembler(local_node_id=v.local, promiscuous=v.promiscuous, timeout_ms=v.timeout_ms, max_slots=v.slots)
    problems = []
    for step in v.steps:
        where = f"{v.path.name}:{step.line}"
        if step.op == "frame":
            assert step.frame is not None
            t = rx.push(step.frame, step.t_ms)
            got = (
                None
                if t is None
                else (
                    MESSAGE_CLASSES[t.id.kind].DESCRIPTOR.name,
                    t.id.source,
                    t.id.destination,
                    t.transfer_id,
                    t.timestamp_ms,
                    t.payload.hex(),
                )
            )
            want = (
                None
                if step.delivers is None
                else (
                    MESSAGE_CLASSES[step.delivers.kind].DESCRIPTOR.name,
                    step.delivers.source,
                    step.delivers.destination,
                    step.delivers.transfer_id,
                    step.delivers.timestamp_ms,
                    step.delivers.payload.hex(),
                )
            )
            if got != want:
                problems.append(f"{where}: delivered {got}, expected {want}")
        elif step.op == "expire":
            rx.expire(step.t_ms)
        else:
            got_counters = {name: getattr(rx.counters, name) for name in RX_COUNTERS}
            wrong = {
                n: (got_counters[n], want_n) for n, want_n in (step.counters or {}).items() if got_counters[n] != want_n
            }
            if wrong:
                problems.append(f"{where}: counters (got, expected) {wrong}")
    if rx.counters.decode_errors or rx.counters.range_errors:
        problems.append(f"{v.path.name}: the reassembler moved a decode counter")
    return problems


def test_the_vectors_are_there():
    # A missing or renamed directory must fail, not leave zero parametrized cases.
    assert len(PATHS) >= 15, PATHS


@pytest.mark.parametrize("path", PATHS, ids=lambda p: p.stem)
def test_reassembler_conforms(path):
    problems = run(parse_rx(path))  # a file that does not parse raises: a failure, not a skip
    assert not problems, "\n".join(problems)


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "x.rxvec"
    p.write_text(text)
    return p


ALL_ZERO = "counters " + " ".join(f"{n}=0" for n in RX_COUNTERS)


@pytest.mark.parametrize(
    "text,error",
    [
        ("frame 1 140 00e0\n", "must end with a counters line"),
        ("frame 1 140 00e0\ncounters frames=1\n", "missing transfers"),
        ("frame 1 140 00e0\n" + ALL_ZERO + " frames=1\n", "frames twice"),
        ("frame 1 140 00e0\n" + ALL_ZERO.replace("frames=0", "frame=1") + "\n", "'frame=1'"),
        ("frame -1 140 00e0\n" + ALL_ZERO + "\n", "not a number"),
        ("frame 0x100000000 140 00e0\n" + ALL_ZERO + "\n", "not a number"),
        ("frame 1 140 0e0\n" + ALL_ZERO + "\n", "not hex"),
        ("frame 1 0x140 00e0\n" + ALL_ZERO + "\n", "frame id"),
        ("frame 1 140\n" + ALL_ZERO + "\n", "takes 3 values"),
        ("transfer IrShare 1 0 0 1 00\n" + ALL_ZERO + "\n", "must follow the frame"),
        ("frame 1 140 00e0\ntransfer Nothing 1 0 0 1 00\n" + ALL_ZERO + "\n", "unknown kind"),
        (
            "frame 1 140 00e0\ntransfer IrShare 1 0 0 1 00\ntransfer IrShare 1 0 0 1 00\n" + ALL_ZERO + "\n",
            "must follow the frame",
        ),
        ("frame 1 140 00e0\nslots 2\n" + ALL_ZERO + "\n", "before the first frame"),
        ("slots 17\nframe 1 140 00e0\n" + ALL_ZERO + "\n", "outside 1..16"),
        ("slots 0\nframe 1 140 00e0\n" + ALL_ZERO + "\n", "outside 1..16"),
        ("local 128\nframe 1 140 00e0\n" + ALL_ZERO + "\n", "outside 0..127"),
        ("expire 5\n" + ALL_ZERO + "\n", "no frame"),
        ("frobnicate 1\n", "unknown statement"),
    ],
)
def test_a_bad_vector_file_is_an_error(tmp_path, text, error):
    with pytest.raises(ValueError, match=error) as e:
        parse_rx(write(tmp_path, text))
    assert "x.rxvec:" in str(e.value)


def test_the_runner_reports_a_wrong_expectation(tmp_path):
    # IrShare 0x0140 (source 5) payload 00: delivered at once, counted once.
    good = (
        "frame 7 140 00e0\ntransfer IrShare 5 0 0 7 00\n"
        + ALL_ZERO.replace("frames=0", "frames=1").replace("transfers=0", "transfers=1")
        + "\n"
    )
    assert run(parse_rx(write(tmp_path, good))) == []
    assert "delivered" in run(parse_rx(write(tmp_path, good.replace("IrShare 5 0 0 7", "IrShare 5 0 0 8"))))[0]
    assert "counters" in run(parse_rx(write(tmp_path, good.replace("frames=1", "frames=2"))))[0]
    silent = good.replace("transfer IrShare 5 0 0 7 00\n", "")
    assert "expected None" in run(parse_rx(write(tmp_path, silent)))[0]


def test_the_checker_notices_a_bad_rx_vector(tmp_path):
    (tmp_path / "rx").mkdir()
    bad = tmp_path / "rx" / "x.rxvec"
    bad.write_text("frame 1 140 00e0\n")
    assert main(["--dir", str(tmp_path)]) == 1
    bad.write_text("frame 1 140 00e0\n" + ALL_ZERO + "\n")
    assert main(["--dir", str(tmp_path)]) == 0
