"""The paper's experiments, run on the real cbla-sim binary over 10 seeds.

Each check may miss on at most one seed (learning is stochastic; the seeds
are fixed, so a run is reproducible). Build first; CBLA_BUILD_DIR points at
the build tree (default build/native).
"""
from __future__ import annotations

import csv
import json
import os
import subprocess
from pathlib import Path

import pytest

from cbla.experiments import exp1_checks, exp2_checks, protocell, run_sim

ROOT = Path(__file__).resolve().parents[2]
BUILD = Path(os.environ.get("CBLA_BUILD_DIR", ROOT / "build" / "native"))
SIM = BUILD / "cbla-sim"
SEEDS = range(1, 11)
ALLOWED_MISSES = 1

pytestmark = pytest.mark.skipif(not SIM.exists(), reason=f"{SIM} not built")


def run(tmp: Path, scenario: str, seed: int, *extra: str) -> dict:
    out = tmp / f"{scenario}-{seed}-{'-'.join(extra) or 'cbla'}"
    s = run_sim(SIM, scenario, seed, out, *extra, timeout_s=120)
    s["_dir"] = out
    return s


def passes(results) -> int:
    return sum(1 for ok in results if ok)


@pytest.fixture(scope="module")
def exp1_runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("exp1")
    return [run(tmp, "exp1", s) for s in SEEDS]


@pytest.fixture(scope="module")
def exp2_runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("exp2")
    return [run(tmp, "exp2", s) for s in SEEDS]


def check_share(runs, checks, name):
    """Asserts that observation `name` holds on all runs but ALLOWED_MISSES."""
    ok = [checks(r)[name] for r in runs]
    assert passes(ok) >= len(ok) - ALLOWED_MISSES, (name, ok)


def test_exp1_runs_2500_steps_without_idle(exp1_runs):
    for s in exp1_runs:
        n = protocell(s)
        assert n["steps"] == 2500
        assert n["idle_intervals"] == []
        assert s["duration_s"] == pytest.approx(125.0)


def test_exp1_action_rises_from_first_quarter_to_second_half(exp1_runs):
    check_share(exp1_runs, exp1_checks, "rise")


def test_exp1_splits_into_at_least_two_regions(exp1_runs):
    check_share(exp1_runs, exp1_checks, "regions")


def test_exp1_dimmest_region_is_best_predicted(exp1_runs):
    check_share(exp1_runs, exp1_checks, "dimmest_best")


def test_exp1_dimmest_region_value_falls_after_its_error_drops(exp1_runs):
    check_share(exp1_runs, exp1_checks, "value_falls")


def test_exp2_idle_before_entry_wake_together_idle_at_end(exp2_runs):
    for s in exp2_runs:
        assert s["entry"]["first_entry_s"] == pytest.approx(390.0)
        assert len(s["entry"]["nodes"]) == 4
    for name in ("idle_at_entry", "wake", "together", "idle_at_end"):
        check_share(exp2_runs, exp2_checks, name)


def test_exp2_steps_csv_matches_summary(exp2_runs):
    s = exp2_runs[0]
    counts = {}
    with open(s["_dir"] / "steps.csv", newline="") as f:
        for row in csv.DictReader(f):
            key = f"{row['board']}/{row['node']}"
            counts[key] = counts.get(key, 0) + 1
    assert counts == {k: v["steps"] for k, v in s["nodes"].items()}
    # 900 s at 0.05 s and at 12.5 s per step (the first period only sets S(0)).
    assert counts["1/protocell"] == pytest.approx(18000, abs=2)
    assert counts["1/tentacle1"] == pytest.approx(72, abs=1)
    assert (s["_dir"] / "trees" / "1_protocell.json").exists()


def test_exp1_band_cbla_avoids_the_unlearnable_band(tmp_path):
    ok = []
    pairs = []
    for seed in SEEDS:
        c = protocell(run(tmp_path, "exp1_band", seed))["band_fraction"]
        r = protocell(run(tmp_path, "exp1_band", seed, "--policy", "random"))["band_fraction"]
        pairs.append((round(c, 3), round(r, 3)))
        ok.append(c < r)
    assert passes(ok) >= len(ok) - ALLOWED_MISSES, pairs


def test_same_seed_same_run(tmp_path):
    a = (run(tmp_path / "a", "exp1", 7)["_dir"] / "steps.csv").read_bytes()
    b = (run(tmp_path / "b", "exp1", 7)["_dir"] / "steps.csv").read_bytes()
    assert a == b


def test_bad_scenario_exits_2_with_a_message(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"duration_s": 10, "boards": [{"id": 1, "nodes": ["protocell"]}],
                               "params": {"protocell": {"kga_window": 999}}}))
    r = subprocess.run([str(SIM), str(bad), "--out", str(tmp_path / "o")], capture_output=True, text=True)
    assert r.returncode == 2
    assert "kga_window" in r.stderr
    r = subprocess.run([str(SIM), "no-such-scenario", "--out", str(tmp_path / "o")], capture_output=True, text=True)
    assert r.returncode == 2


def test_row4_boards_wake_in_the_order_the_occupant_passes(tmp_path):
    # Boards stand at x = 0, 1.2, 2.4, 3.6 m; the occupant walks past them
    # left to right at 300 s. Each board's Protocell reads its own IR and its
    # neighbours' over the bus. (The scenario's return walk at 600 s is
    # reported in summary.json but not asserted: by then some engines are
    # awake on their own, and neighbouring boards see each other's IR, so
    # adjacent boards may wake within the same Protocell window.)
    runs = [run(tmp_path, "row4", s) for s in SEEDS]
    there = [r["wake_order"][0]["board_order"] == [1, 2, 3, 4] for r in runs]
    assert passes(there) >= len(runs) - ALLOWED_MISSES, [r["wake_order"][0] for r in runs]
    for r in runs:
        for node, t in r["wake_order"][0]["left_idle_at_s"].items():
            if node.endswith("/protocell"):
                assert t is not None and 300.0 <= t <= 312.0, (node, t)


def test_thinned_output_leaves_the_results_alone(tmp_path):
    full = run(tmp_path, "exp2", 4, "--duration", "200")
    thin = run(tmp_path, "exp2", 4, "--duration", "200", "--steps-every", "7", "--no-bus-log")
    assert not (thin["_dir"] / "bus.log").exists() and (full["_dir"] / "bus.log").exists()
    with open(thin["_dir"] / "steps.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert rows and all(int(r["step"]) % 7 == 0 for r in rows)
    with open(full["_dir"] / "steps.csv", newline="") as f:
        kept = [r for r in csv.DictReader(f) if int(r["step"]) % 7 == 0]
    assert rows == kept, "the rows kept are the full run's rows"
    for s in (full, thin):
        for k in ("_dir", "wall_s", "sim_speed"):
            s.pop(k, None)
    assert thin == full, "summary.json counts every step either way"


def test_bad_thinning_arguments_are_refused(tmp_path):
    for bad in ("0", "-3", "2.5", "many"):
        r = subprocess.run([str(SIM), "exp1", "--out", str(tmp_path / "o"), "--steps-every", bad],
                           capture_output=True, text=True)
        assert r.returncode == 2 and "--steps-every" in r.stderr, (bad, r.stderr)
    r = subprocess.run([str(SIM), "--help"], capture_output=True, text=True)
    assert r.returncode == 0 and "--steps-every" in r.stdout and "--no-bus-log" in r.stdout
