"""Bus load as `cbla web` computes it: exact frame lengths, stuff bits
included, checked against hand-computed frames and against the simulated
bus's own load over a whole run of the real simulator."""

import json

import can
import pytest
from test_cli_support import run_simulator, sim_binary

from cbla.web.busload import crc15, frame_bits, stuff_bits


def test_hand_computed_frames():
    # The same frames as the simulator's own bit-level tests (test_can_bits.cpp).
    assert frame_bits(0, bytes(8)) == 150  # all zeros: 19 stuff bits
    assert frame_bits(0, b"\x55" * 8) == 137  # alternating data: 6 stuff bits
    assert frame_bits(0x100, b"") == 74  # a stuff bit starts the next run
    assert frame_bits(1 << 29, b"") == 0 and frame_bits(1, bytes(9)) == 0


def test_crc15_check_value():
    # CRC-15/CAN over the ASCII bits of "123456789" is 0x059E.
    data = int.from_bytes(b"123456789", "big")
    assert crc15(data, 72) == 0x059E
    assert crc15(data << 3 | 0b101, 75) != crc15(data, 72)  # odd bit counts are not truncated


def test_stuffing_runs():
    assert stuff_bits("0000") == 0
    assert stuff_bits("00000") == 1
    assert stuff_bits("0000011110") == 2  # the stuffed '1' plus four '1's make five
    assert stuff_bits("0000000000") == 2  # one per five after a stuff bit
    assert stuff_bits("00000111") == 1  # ... plus three make four: no more


@pytest.mark.skipif(not sim_binary().exists(), reason=f"cbla-sim not built at {sim_binary()}")
def test_load_equals_the_simulated_bus(tmp_path):
    run = tmp_path / "run"
    run_simulator("row4", run, 30)
    summary = json.loads((run / "summary.json").read_text())
    frames = list(can.LogReader(str(run / "bus.log")))
    bits = sum(frame_bits(m.arbitration_id, bytes(m.data[: m.dlc])) for m in frames)
    assert len(frames) == summary["bus"]["frames"] > 1000
    load_pct = 100.0 * bits / summary["bus"].get("bitrate", 1_000_000) / summary["duration_s"]
    assert load_pct == pytest.approx(summary["bus"]["load_pct"], abs=2e-5)
