"""Issue 22 R8: a `kill -9` of a real `cbla log` on the real simulator loses
at most about a second of the recording, in every format python-can can
flush (.log .asc .csv .blf .db; .mf4 cannot: docs/host.md)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time

import can
import pytest
from test_cli_support import bus_args, cli, sim_binary, simulator

from cbla.cli import EXIT_OK

pytestmark = pytest.mark.skipif(not sim_binary().exists(), reason=f"cbla-sim not built at {sim_binary()}")

FORMATS = [".log", ".asc", ".csv", ".blf", ".db"]
RECORD_S = 6.0
# What a killed recording may miss at its end: the flush interval (0.5 s)
# and the time the kill takes to land, with room for a loaded machine.
MAY_LOSE_S = 1.5


def readable_frames(path) -> list[can.Message]:
    """Every frame can.LogReader reads, up to where the file was cut."""
    got: list[can.Message] = []
    try:
        with can.LogReader(str(path)) as reader:
            for m in reader:
                got.append(m)
    except Exception:  # the cut end of a killed file: what was read before counts
        pass
    return got


TAIL = 5


def bus_time_of_last(frames: list[can.Message], seen: list[tuple[float, int, bytes]]) -> float:
    """When the bus carried the last frame of a recording: its last TAIL frames
    found in what the test's own client heard (formats keep time differently:
    BLF and ASC from their first frame), by content, not by timestamp."""
    tail = [(m.arbitration_id, bytes(m.data)) for m in frames[-TAIL:]]
    for k in range(len(seen) - TAIL, -1, -1):
        if [(i, d) for _t, i, d in seen[k : k + TAIL]] == tail:
            return seen[k + TAIL - 1][0]
    raise AssertionError("the recording's last frames were never on the bus")


def test_kill_9_loses_at_most_about_a_second(tmp_path):
    with simulator(tmp_path / "run", "exp2", duration=120) as (port, _sim):
        # The test's own python-can client: what the bus carried until the kill.
        watch = can.Bus(interface="socketcand", host="127.0.0.1", port=port, channel="can0")
        seen: list[tuple[float, int, bytes]] = []
        stop = threading.Event()

        def follow():
            while not stop.is_set():
                m = watch.recv(timeout=0.1)
                if m is not None:
                    seen.append((m.timestamp, m.arbitration_id, bytes(m.data)))

        follower = threading.Thread(target=follow, daemon=True)
        follower.start()
        env = dict(os.environ)
        env.pop("CBLA_INTERFACE", None)
        logs = {
            suffix: subprocess.Popen(
                [sys.executable, "-m", "cbla.cli", *bus_args(port), "log", "-o", str(tmp_path / f"rec{suffix}")]
                + ["--no-status"],
                stdout=subprocess.DEVNULL,
                stderr=subprocess.PIPE,
                env=env,
            )
            for suffix in FORMATS
        }
        try:
            time.sleep(RECORD_S)
            for p in logs.values():
                assert p.poll() is None, p.stderr.read() if p.stderr else ""
            for p in logs.values():
                p.send_signal(signal.SIGKILL)
            killed_at = seen[-1][0] if seen else 0.0
            for p in logs.values():
                p.wait(timeout=10)
        finally:
            stop.set()
            follower.join(timeout=2)
            watch.shutdown()
            for p in logs.values():
                if p.poll() is None:
                    p.kill()
    assert killed_at > 2.0, "the bus carried frames while recording"
    for suffix in FORMATS:
        rec = tmp_path / f"rec{suffix}"
        frames = readable_frames(rec)
        assert len(frames) >= TAIL, f"{suffix}: nothing readable after kill -9"
        lost = killed_at - bus_time_of_last(frames, seen)
        assert lost <= MAY_LOSE_S, f"{suffix}: the last {lost:.2f} s are lost"
        jsonl = tmp_path / f"rec{suffix}.jsonl"
        assert jsonl.stat().st_size > 0, f"{suffix}.jsonl"
    # The killed BLF decodes without a traceback (its header is kept up to date).
    p = cli("decode", tmp_path / "rec.blf", "-o", tmp_path / "blf.jsonl")
    assert p.returncode == EXIT_OK and "Traceback" not in p.stderr, p.stderr
