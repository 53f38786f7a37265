"""One clock for a recording: `cbla log` into every format python-can reads
back, then `cbla decode` of the file, its .jsonl and `cbla plot` all give the
same times (s since the recording's first frame), whatever the format keeps.
Real simulator, real python-can socketcand client and readers."""

from __future__ import annotations

import csv
import json
import time

import pytest
from test_cli_support import bus_args, cli, cli_bg, sim_binary, simulator

from cbla.cli import EXIT_OK
from cbla.logging_ import CLOCK_NOTE

pytestmark = pytest.mark.skipif(not sim_binary().exists(), reason="cbla-sim not built")
SUFFIXES = (".blf", ".log", ".asc", ".csv")


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("clock")
    with simulator(tmp / "run", "exp2", duration=120) as (port, _proc):
        time.sleep(5.0)  # the simulator's board time is well past 0 when the recordings start
        logs = [
            cli_bg(*bus_args(port), "log", "-o", tmp / f"s{suf}", "--duration", "4", "--no-status") for suf in SUFFIXES
        ]
        for p in logs:
            p.wait(timeout=60)  # --duration ends each
            assert p.returncode == EXIT_OK, p.stderr.read() if p.stderr else ""
    return tmp


def decoded(path):
    p = cli("decode", path, check_rc=EXIT_OK)
    assert CLOCK_NOTE in p.stderr
    return [json.loads(line) for line in p.stdout.splitlines()]


@pytest.mark.parametrize("suffix", SUFFIXES)
def test_decode_of_the_file_and_its_jsonl_agree(recordings, suffix):
    frames = decoded(recordings / f"s{suffix}")
    live = decoded(recordings / f"s{suffix}.jsonl")
    assert len(frames) == len(live) > 20
    for a, b in zip(frames, live, strict=True):
        assert (a["kind"], a["source"], a["transfer_id"]) == (b["kind"], b["source"], b["transfer_id"])
        assert abs(a["timestamp"] - b["timestamp"]) < 2e-3, (suffix, a, b)
    # Seconds since the first frame: not the simulator's board time (5 s and more), not a date.
    assert 0.0 <= frames[0]["timestamp"] < 1.0
    assert 3.0 < frames[-1]["timestamp"] < 5.0


@pytest.mark.parametrize("suffix", SUFFIXES)
def test_plot_of_a_recording_uses_the_same_clock(recordings, suffix, tmp_path):
    source = recordings / f"s{suffix}"
    cli("plot", source, "--out", tmp_path / "fig", check_rc=EXIT_OK)
    steps = [r for r in decoded(source) if r["kind"] == "step_telemetry"]
    # cbla plot rebuilds steps.csv from the same records; read it back through the figures' loader.
    from cbla.plot import recording_to_run

    run = recording_to_run(source, tmp_path / "run")
    with open(run / "steps.csv", newline="") as f:
        t = [float(r["t"]) for r in csv.DictReader(f)]
    assert t == pytest.approx([r["timestamp"] for r in steps], abs=1e-6)
    assert json.loads((run / "summary.json").read_text())["clock"] == CLOCK_NOTE
