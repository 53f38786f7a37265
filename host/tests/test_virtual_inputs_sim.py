"""Virtual inputs and exp3 (issue 19) on the real simulator binary: the
scenario keys are validated, a light event changes what the Protocell reads
and nothing else, --virtual-inputs adds the inputs to S, and the exp3 / row
measures read what the runs did."""

from __future__ import annotations

import csv
import json
import math
import subprocess
from pathlib import Path

import pytest
from test_cli_support import REPO, sim_binary

from cbla import experiments as ex

SIM = sim_binary()
pytestmark = pytest.mark.skipif(not SIM.exists(), reason=f"cbla-sim not built at {SIM} (set CBLA_BUILD_DIR)")


def run_sim(*args, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([str(SIM), *map(str, args)], capture_output=True, text=True, timeout=timeout, cwd=REPO)


def exp3_with(tmp_path: Path, **changes) -> Path:
    d = json.loads((REPO / "scenarios" / "exp3.json").read_text())
    d.update(changes)
    p = tmp_path / "exp3_edited.json"
    p.write_text(json.dumps(d))
    return p


@pytest.mark.parametrize(
    "changes,message",
    [
        ({"light_events": [{"at_s": 600, "room_lux": 200}, {"at_s": 100, "room_lux": 50}]}, "time order"),
        ({"light_events": [{"at_s": 1000, "room_lux": 200}]}, "light_events[0].at_s"),
        ({"light_events": [{"at_s": 10, "room_lux": -1}]}, "room_lux"),
        ({"light_events": [{"at_s": 10}]}, "needs at_s and room_lux"),
        ({"light_events": [{"at_s": 10, "room_lux": 5, "lux": 1}]}, "lux"),
        ({"light_events": {"at_s": 10}}, "must be an array"),
        ({"physics": {"protocell": {"linear_response": True}}}, "lux) light path"),
        ({"virtual_inputs": 1}, "virtual_inputs"),
    ],
)
def test_bad_light_events_and_virtual_inputs_keys_are_refused(tmp_path, changes, message):
    r = run_sim(exp3_with(tmp_path, **changes), "--out", tmp_path / "o", "--quiet", "--duration", "1")
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert message in r.stderr, r.stderr
    assert not (tmp_path / "o").exists()


def test_a_bad_virtual_inputs_option_is_refused(tmp_path):
    r = run_sim("exp3", "--out", tmp_path / "o", "--quiet", "--virtual-inputs", "yes")
    assert r.returncode == 2 and "--virtual-inputs must be on or off" in r.stderr, r.stderr


def _rows(run: Path, node: str) -> list[dict[str, str]]:
    with (run / "steps.csv").open() as f:
        return [r for r in csv.DictReader(f) if r["node"] == node]


def test_the_light_event_is_seen_by_the_protocells_light_sensor_only(tmp_path):
    # Idle mode on and a fixed seed: the same actions before the switch at
    # 60 s; after it the Protocell reads the brighter room. Compared where
    # the LED has been off for two steps (the cell is slow): a resting
    # Protocell mostly chooses its idle action, LED off.
    runs = {}
    for name, events in (("switched", [{"at_s": 60, "room_lux": 200}]), ("dim", [])):
        sc = exp3_with(tmp_path, duration_s=100, idle=True, light_events=events)
        if not events:
            d = json.loads(sc.read_text())
            del d["light_events"]
            sc.write_text(json.dumps(d))
        out = tmp_path / name
        r = run_sim(sc, "--out", out, "--quiet", "--seed", "7")
        assert r.returncode == 0, r.stderr
        runs[name] = out
    on, off = _rows(runs["switched"], "protocell"), _rows(runs["dim"], "protocell")
    assert [r["m0"] for r in on if float(r["t"]) <= 60.0] == [r["m0"] for r in off if float(r["t"]) <= 60.0]

    def dark_light(rows, t0, t1):  # readings with the LED off for this step and the one before
        xs = [
            float(r["s0"])
            for prev, r in zip(rows, rows[1:], strict=False)
            if t0 < float(r["t"]) <= t1 and float(r["applied_m"]) < 5.0 and float(prev["applied_m"]) < 5.0
        ]
        assert len(xs) > 20, len(xs)
        return sum(xs) / len(xs)

    assert dark_light(on, 61.0, 100.0) - dark_light(off, 61.0, 100.0) > 500.0  # 50 -> 200 lux: ~800 counts
    summary = json.loads((runs["switched"] / "summary.json").read_text())
    assert summary["light_events"] == [{"at_s": 60.0, "room_lux": 200.0}]
    assert summary["virtual_inputs"] is False
    # The Tentacles' sensors do not see the light (and without virtual inputs
    # nothing of the Protocell reaches them): their steps are the same.
    for node in ("tentacle1", "tentacle2", "tentacle3"):
        keys = ("t", "m0", "s0", "s1", "s2", "s3")
        t_on, t_off = _rows(runs["switched"], node), _rows(runs["dim"], node)
        assert t_on and [[r[k] for k in keys] for r in t_on] == [[r[k] for k in keys] for r in t_off], node


def test_virtual_inputs_on_add_cluster_activity_to_every_tentacle(tmp_path):
    out = tmp_path / "on"
    r = run_sim("exp3", "--out", out, "--quiet", "--duration", "100", "--virtual-inputs", "on")
    assert r.returncode == 0, r.stderr
    assert json.loads((out / "summary.json").read_text())["virtual_inputs"] is True
    for node in ("tentacle1", "tentacle2", "tentacle3"):
        rows = _rows(out, node)
        assert rows and all(r["s4"] != "" for r in rows), node  # [accel x, y, z, IR, cluster_activity]
        assert all(0.0 <= float(r["s4"]) <= 4095.0 for r in rows)
        assert len({r["s4"] for r in rows}) > 1, "the cluster's activity moves"
    # The lone board has no neighbours: the Protocell keeps [light, IR].
    assert all(r["s2"] == "" for r in _rows(out, "protocell"))


def _summary(intervals: dict[str, list[list[float]]], event: float = 600.0, end: float = 900.0) -> dict:
    return {
        "duration_s": end,
        "light_events": [{"at_s": event, "room_lux": 200.0}],
        "nodes": {k: {"idle_intervals": v} for k, v in intervals.items()},
    }


def test_exp3_measures_follow_stay_and_rest():
    base = {"1/protocell": [[10.0, 601.0]], "1/tentacle1": [[50.0, 620.0]], "1/tentacle2": [[60.0, 900.0]]}
    m = ex.exp3_metrics(_summary({**base, "1/tentacle3": [[55.0, 630.0]]}))
    assert m["protocell_wake"] == 1.0 and m["tentacles_idle_at_wake"] == 3.0
    assert m["tentacles_followed"] == 2.0  # tentacle2 stays idle to the end
    assert m["followed"] == 0.0 and m["stayed"] == 0.0
    assert m["rest_s"] == 60.0 and m["rest_censored"] == 0.0
    followed = ex.exp3_metrics(
        _summary({**base, "1/tentacle2": [[60.0, 640.0]], "1/tentacle3": [[55.0, 700.0]]})
    )  # 700 > 601 + 37.5: too late
    assert followed["followed"] == 0.0
    ok = ex.exp3_metrics(_summary({**base, "1/tentacle2": [[60.0, 638.0]], "1/tentacle3": [[55.0, 610.0]]}))
    assert ok["followed"] == 1.0
    stay = ex.exp3_metrics(_summary({**base, "1/tentacle1": [[50.0, 900.0]], "1/tentacle3": [[55.0, 640.0]]}))
    assert stay["stayed"] == 1.0
    late = ex.exp3_metrics(_summary({**base, "1/protocell": [[10.0, 603.0]], "1/tentacle3": [[55.0, 610.0]]}))
    assert late["protocell_wake"] == 0.0 and late["followed"] == 0.0  # the Protocell took more than 2 s
    restless = ex.exp3_metrics(_summary({"1/protocell": [[10.0, 601.0]], "1/tentacle1": [[700.0, 710.0]]}))
    assert restless["rest_censored"] == 1.0 and restless["rest_s"] == 600.0
    assert restless["tentacles_idle_at_wake"] == 0.0 and restless["followed"] == 0.0
    assert math.isinf(ex.first_rest_s({"a": {"idle_intervals": [[1.0, 2.0]]}, "b": {"idle_intervals": []}}, 9.0))


def _write_steps(path: Path, rows: list[tuple[float, float, str, int, int]]) -> None:
    """steps.csv rows (t, t_select, node, applied_m, idle) with the columns exp3_wake_causes reads."""
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t", "t_select", "board", "node", "applied_m", "idle"])
        for t, ts, node, m, idle in rows:
            w.writerow([f"{t:.3f}", f"{ts:.3f}", "1", node, m, idle])


def test_exp3_wake_causes_sort_idle_periods_by_the_siblings_wires(tmp_path):
    # Periods end at 12.5, 25, ... A row at t: the motion applied in (t - 12.5, t], chosen in idle mode or not.
    t1 = [(12.5, 0, 0), (25.0, 0, 1), (37.5, 0, 1), (50.0, 1, 0), (62.5, 0, 1), (75.0, 0, 1)]
    t2 = [(12.5, 0, 1), (25.0, 0, 1), (37.5, 3, 0), (50.0, 3, 0), (62.5, 3, 0), (75.0, 3, 0)]
    t3 = [(12.5, 0, 1), (25.0, 0, 1), (37.5, 0, 1), (50.0, 0, 1), (62.5, 0, 1), (75.0, 0, 1)]
    named = (("tentacle1", t1), ("tentacle2", t2), ("tentacle3", t3))
    rows = [(t, t - 12.5, name, m, idle) for name, r in named for t, m, idle in r]
    # The LED: 0 % before the switch at 60 s, 45 % for a period from the wake at 61 s.
    rows += [(ts + 0.05, ts, "protocell", 0, 1) for ts in (48.0, 55.0, 59.95)]
    rows += [(ts + 0.05, ts, "protocell", 45, 0) for ts in (61.0, 65.0, 73.45)]
    _write_steps(tmp_path / "steps.csv", rows)
    m = ex.exp3_wake_causes(tmp_path, 60.0, 61.0)
    # Wire changes: tentacle2 0 -> centre at 37.5, tentacle1 0 -> left at 50 and back at 62.5. Idle
    # periods before the switch that count (a row follows): tentacle1 25 (quiet, stays), 37.5 (sibling,
    # wakes); tentacle2 12.5 (quiet, stays), 25 (quiet, wakes: its own choice); tentacle3 12.5 and 25
    # (quiet, stay), 37.5 and 50 (sibling, stay). The periods ending at 62.5 and 75 are after the switch.
    assert m["tentacle_idle_periods_sibling"] == 3.0
    assert m["tentacle_wakes_sibling"] == 1.0
    assert m["tentacle_idle_periods_quiet"] == 5.0
    assert m["tentacle_wakes_quiet"] == 1.0
    # 45 % of the LED's range, one of the three other nodes' shares of 4095 counts.
    assert m["led_step_at_wake"] == pytest.approx(0.45 * 4095.0 / 3.0)


def test_exp3_wake_causes_on_the_real_simulator(tmp_path):
    got = {}
    for arm in ("on", "off"):
        out = tmp_path / arm
        r = run_sim("exp3", "--out", out, "--quiet", "--no-bus-log", "--seed", "1", "--virtual-inputs", arm)
        assert r.returncode == 0, r.stderr
        got[arm] = ex.exp3_metrics(json.loads((out / "summary.json").read_text()), out)
    for m in got.values():
        for kind in ("sibling", "quiet"):
            assert 0.0 <= m[f"tentacle_wakes_{kind}"] <= m[f"tentacle_idle_periods_{kind}"]
        assert abs(m["led_step_at_wake"]) <= 4095.0 / 3.0  # the LED is one of three nodes in the mean

    # With its siblings' wires in its inputs an idle Tentacle is woken by them; without, it rests through them.
    def rate(m: dict) -> float:
        return m["tentacle_wakes_sibling"] / max(1.0, m["tentacle_idle_periods_sibling"])

    assert rate(got["on"]) > 0.5 > 0.1 > rate(got["off"])


def test_row_measures_count_the_farthest_board_that_woke():
    def board(n, iv):
        return {f"{n}/protocell": iv}

    nodes = {**board(1, [[10.0, 391.0]]), **board(2, [[10.0, 420.0]]), **board(3, [[10.0, 900.0]])}
    nodes.update(board(4, [[300.0, 440.0]]))
    s = {
        "duration_s": 900.0,
        "entry": {"first_entry_s": 390.0},
        "boards": {"1": {}, "2": {}, "3": {}, "4": {}},
        "nodes": {k: {"idle_intervals": v} for k, v in nodes.items()},
    }
    m = ex.row_metrics(s)
    assert [m[f"board{b}_woke"] for b in (1, 2, 3, 4)] == [1.0, 1.0, 0.0, 1.0]
    assert m["farthest_woken"] == 4.0 and m["board2_latency_s"] == 30.0
    assert math.isinf(m["board3_latency_s"])
    assert m["control_board4_idle_at_entry"] == 1.0 and m["control_farthest_woken"] == 0.0  # at 300 s
