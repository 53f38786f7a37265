"""The end of a simulated run (docs/simulator.md, "The end of a run"): a run
whose duration ends on a Tentacle period boundary, or within the three ticks
of the round after it, completes the round before it stops, so every period
that ended within the run is learned and recorded, and summary.json counts
exactly the records of steps.csv. The real simulator, exp2 (900 s, a multiple
of the Tentacles' 12.5 s period)."""

from __future__ import annotations

import csv
import json
import signal
import subprocess
import time
from collections import Counter
from pathlib import Path

import pytest
from test_cli_support import REPO, sim_binary

pytestmark = pytest.mark.skipif(not sim_binary().exists(), reason=f"cbla-sim not built at {sim_binary()}")

SEED = "3"
TENTACLE_PERIOD_S = 12.5  # board::BoardConfig::tentacle_period_s, exp2's
TENTACLES = ("tentacle1", "tentacle2", "tentacle3")


def run(out: Path, *extra: str) -> tuple[list[dict], dict, bytes]:
    cmd = [str(sim_binary()), "exp2", "--out", str(out), "--seed", SEED, "--quiet", "--no-bus-log", *extra]
    subprocess.run(cmd, cwd=REPO, check=True, timeout=120, capture_output=True)
    raw = (out / "steps.csv").read_bytes()
    with open(out / "steps.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    return rows, json.loads((out / "summary.json").read_text()), raw


def assert_summary_counts_the_records(rows: list[dict], summary: dict) -> None:
    per_node = Counter(f"{r['board']}/{r['node']}" for r in rows)
    assert summary["steps"] == len(rows)
    assert {k: v["steps"] for k, v in summary["nodes"].items()} == dict(per_node)


@pytest.fixture(scope="module")
def longer(tmp_path_factory):
    """The same seed run 1 s longer: the reference for what a run of 900 s must hold."""
    return run(tmp_path_factory.mktemp("run901") / "run", "--duration", "901")


@pytest.mark.parametrize("duration", [None, "900.01", "900.02"])
def test_a_run_ending_in_a_tentacle_round_completes_and_records_it(tmp_path, longer, duration):
    rows, summary, raw = run(tmp_path / "run", *(["--duration", duration] if duration else []))
    end = 900.0 if duration is None else float(duration)
    ref_rows, _, ref_raw = longer
    # Every period that ended within the run is learned and recorded: one
    # record per Tentacle per 12.5 s, the last one the period ending at 900 s.
    for node in TENTACLES:
        mine = [r for r in rows if r["node"] == node]
        assert len(mine) == int(900 / TENTACLE_PERIOD_S), node
        assert (mine[-1]["t"], mine[-1]["t_select"]) == ("900.000", "887.500"), node
    # Exactly what the longer run recorded up to the end, byte for byte: the
    # learning is the same, only the records of the round are no longer lost.
    assert ref_raw.startswith(raw)
    assert rows == [r for r in ref_rows if float(r["t"]) <= end]
    assert_summary_counts_the_records(rows, summary)
    assert summary["duration_s"] == pytest.approx(end)
    # The round's three ticks (10, 20, 30 ms after the boundary) ran, no more.
    assert summary["last_tick_s"] == pytest.approx(900.03)


def test_a_run_ending_before_the_boundary_opens_no_round(tmp_path, longer):
    rows, summary, _ = run(tmp_path / "run", "--duration", "899.99")
    ref_rows, _, _ = longer
    assert [sum(r["node"] == n for r in rows) for n in TENTACLES] == [71, 71, 71]
    assert rows == [r for r in ref_rows if float(r["t"]) <= 899.99]
    assert_summary_counts_the_records(rows, summary)
    assert summary["last_tick_s"] == pytest.approx(899.99)


def test_an_interrupted_run_still_writes_a_summary_counting_its_records(tmp_path):
    out = tmp_path / "run"
    cmd = [str(sim_binary()), "exp2", "--out", str(out), "--seed", SEED, "--quiet", "--no-bus-log", "--realtime"]
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    time.sleep(13.5)  # past the first Tentacle round (12.5 s)
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=30) == 130
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is True
    with open(out / "steps.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert all(sum(r["node"] == n for r in rows) == 1 for n in TENTACLES)
    assert_summary_counts_the_records(rows, summary)
