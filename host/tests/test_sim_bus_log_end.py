"""bus.log at the end of a simulated run (docs/simulator.md, "The end of a
run"): every frame a board handed to its CAN controller before the run
ended, by its duration or by Ctrl-C, is transmitted and in bus.log, and
summary.json's bus counters agree with the file. The real simulator on a
slow bus, where a tick's frames take longer than the tick to send, so the
last tick leaves frames waiting in the controllers' mailboxes; decoded with
the host's own decoder."""

from __future__ import annotations

import csv
import json
import signal
import subprocess
import time
from pathlib import Path

import pytest
from test_cli_support import REPO, sim_binary, stop

from cbla.logging_ import iter_records
from cbla.records import NODE_NAMES

pytestmark = pytest.mark.skipif(not sim_binary().exists(), reason=f"cbla-sim not built at {sim_binary()}")

SEED = "3"


def slow_bus_scenario(path: Path, bitrate: int, **extra) -> Path:
    """exp2 on a bus of `bitrate` bit/s: at 50 kbit/s a Protocell step with
    its telemetry (11 frames) takes about 26 ms, more than the 10 ms tick."""
    sc = json.loads((REPO / "scenarios" / "exp2.json").read_text())
    sc["name"] = "exp2_slow_bus"
    sc["bus"] = dict(sc.get("bus", {}), bitrate=bitrate)
    sc["tree_snapshot_every_s"] = 0
    sc.update(extra)
    path.write_text(json.dumps(sc, indent=1))
    return path


def run(scenario: Path, out: Path, duration: str) -> dict:
    cmd = [str(sim_binary()), str(scenario), "--out", str(out), "--seed", SEED, "--quiet", "--duration", duration]
    subprocess.run(cmd, cwd=REPO, check=True, timeout=120, capture_output=True)
    return json.loads((out / "summary.json").read_text())


def telemetry(run_dir: Path) -> set[tuple[int, int, int]]:
    """(board, node, step) of every StepTelemetry decoded from bus.log."""
    return {
        (r["source"], r["message"].get("node", 0), r["message"].get("step", 0))
        for r in iter_records(run_dir / "bus.log")
        if r["kind"] == "step_telemetry"
    }


def step_times(run_dir: Path) -> dict[tuple[int, int, int], float]:
    with open(run_dir / "steps.csv", newline="") as f:
        return {
            (int(r["board"]), NODE_NAMES.index(r["node"]), int(r["step"])): float(r["t"]) for r in csv.DictReader(f)
        }


def frame_lines(run_dir: Path) -> list[str]:
    return [line for line in (run_dir / "bus.log").read_text().splitlines() if line.startswith("(")]


def assert_counters_agree(summary: dict, lines: list[str]) -> None:
    bus = summary["bus"]
    assert bus["frames_unsent"] == 0, bus
    assert bus["frames_queued"] == bus["frames"] + bus["frames_flushed"], bus
    assert len(lines) == bus["frames"] - bus["dropped"], (len(lines), bus)


@pytest.mark.parametrize(
    "duration",
    [
        "10.05",  # a Protocell step whose telemetry (every 20th step) is sent in the last tick
        "12.5",  # the Tentacles' round: three telemetry transfers and the Protocell's
    ],
)
def test_bus_log_holds_every_frame_the_last_tick_sent(tmp_path, duration):
    scenario = slow_bus_scenario(tmp_path / "slow.json", 50000)
    summary = run(scenario, tmp_path / "run", duration)
    run(scenario, tmp_path / "longer", str(float(duration) + 1.0))
    end = summary["last_tick_s"]
    # The telemetry of every step taken up to the last tick, as the longer
    # run of the same seed delivered it (after the end too, the bus being slow).
    times = step_times(tmp_path / "longer")
    want = {k for k in telemetry(tmp_path / "longer") if times[k] <= end + 1e-9}
    got = telemetry(tmp_path / "run")
    assert got == want, (sorted(want - got), sorted(got - want))
    at_the_end = {k for k, t in step_times(tmp_path / "run").items() if t >= float(duration) - 1e-9}
    assert at_the_end & got, "the steps at the duration were telemetered (the case this test is about)"
    lines = frame_lines(tmp_path / "run")
    assert_counters_agree(summary, lines)
    # the frames still waiting at the last tick went out after it, in virtual time
    assert float(lines[-1][1 : lines[-1].index(")")]) > end


def test_an_interrupted_run_sends_what_its_boards_handed_to_the_bus(tmp_path):
    """Ctrl-C: the run stops at once, and the frames waiting in the
    controllers' mailboxes still go out. At 10 kbit/s with telemetry of
    every step the bus is overloaded, so the mailboxes are never empty."""
    scenario = slow_bus_scenario(tmp_path / "slow.json", 10000, telemetry_every=1)
    out = tmp_path / "run"
    proc = subprocess.Popen(
        [str(sim_binary()), str(scenario), "--out", str(out), "--seed", SEED, "--quiet", "--realtime"],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        time.sleep(2.0)
        assert proc.poll() is None, proc.communicate()
    finally:
        rc = stop(proc, signal.SIGINT)
    assert rc == 130
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is True
    lines = frame_lines(out)
    assert summary["bus"]["frames_queued"] > 100, summary["bus"]
    assert_counters_agree(summary, lines)
    assert float(lines[-1][1 : lines[-1].index(")")]) > summary["last_tick_s"]
