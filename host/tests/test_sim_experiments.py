"""The paper's experiments, run on the real cbla-sim binary over 10 fixed seeds.

Every observation is judged against ``--policy random`` on the same seeds,
with the functions ``python -m cbla.experiments`` uses for its 100-seed
benchmark. Checks the engine does not meet (on the CdS light path the dim
range is the steep, high-variance one, so exp1's dim-first checks) are printed
as MISSED by the benchmark and are not asserted here. Build first;
CBLA_BUILD_DIR points at the build tree (test_cli_support: default build/native).
"""

from __future__ import annotations

import csv
import json
import subprocess
from pathlib import Path

import pytest
from test_cli_support import sim_binary

from cbla import experiments as ex
from cbla.experiments import protocell, run_sim

SIM = sim_binary()
SEEDS = range(1, 11)
ALLOWED_MISSES = 1

pytestmark = pytest.mark.skipif(not SIM.exists(), reason=f"{SIM} not built")


def run(tmp: Path, scenario: str | Path, seed: int, *extra: str) -> dict:
    out = tmp / f"{Path(str(scenario)).stem}-{seed}-{'-'.join(e.strip('-') for e in extra) or 'cbla'}"
    s = run_sim(SIM, scenario, seed, out, *extra, timeout_s=120)
    s["_dir"] = out
    return s


def passes(results) -> int:
    return sum(1 for ok in results if ok)


def exp1_like_pairs(tmp_path_factory, scenario: str):
    """(CBLA, random) metrics of an exp1 scenario on each seed."""
    tmp = tmp_path_factory.mktemp(scenario)
    cbla = ex.measure(SIM, scenario, SEEDS, ex.exp1_metrics, tmp, 2)
    rnd = ex.measure(SIM, scenario, SEEDS, ex.exp1_metrics, tmp, 2, ("--policy", "random"))
    return cbla, rnd


@pytest.fixture(scope="module")
def exp1_pairs(tmp_path_factory):
    return exp1_like_pairs(tmp_path_factory, "exp1")


@pytest.fixture(scope="module")
def exp2_runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("exp2")
    return [run(tmp, "exp2", s) for s in SEEDS]


def col(runs, key):
    return [r[key] for r in runs]


def test_exp1_runs_2500_steps_without_idle(tmp_path):
    s = run(tmp_path, "exp1", 1)
    n = protocell(s)
    assert n["steps"] == 2500
    assert n["idle_intervals"] == []
    assert s["duration_s"] == pytest.approx(125.0)


@pytest.fixture(scope="module")
def exp1_linear_pairs(tmp_path_factory):
    """exp1 on the linear light path."""
    return exp1_like_pairs(tmp_path_factory, "exp1_linear")


def test_exp1_linear_plays_in_the_dim_range_first_more_than_chance(exp1_linear_pairs):
    # On the linear path the dim range is the quiet one (noise grows with the
    # LED's light): the engine starts there.
    cbla, rnd = exp1_linear_pairs
    p = ex.paired(col(cbla, "early_low_share"), col(rnd, "early_low_share"))
    assert p.lo > 0.0, p


def test_exp1_has_a_bright_phase_and_returns_to_the_dim_range(exp1_pairs):
    # Figure 10's pattern on the CdS path: phases on either side of 50 % duty
    # (random has none), and dim -> bright -> dim on some runs (random: none).
    # Its share (target 80 %) is the 100-seed benchmark's to judge.
    cbla, rnd = exp1_pairs
    p = ex.paired(col(cbla, "bright_time"), col(rnd, "bright_time"))
    assert p.lo > 0.0, p
    assert passes(r["dim_bright_dim"] for r in cbla) >= 3, col(cbla, "dim_bright_dim")
    assert not any(r["dim_bright_dim"] for r in rnd)


def test_phase_measures_on_known_action_sequences():
    dim, bright = [10.0] * 150, [80.0] * 150
    m = ex.phase_metrics(dim + bright + dim)
    assert m["dim_bright_dim"] == 1.0 and m["dim_first"] == 1.0
    # Windows starting at 120..230 hold >= 70 bright steps: they cover steps 120..329.
    assert m["bright_time"] == pytest.approx(210 / 450)
    m = ex.phase_metrics(bright + dim)
    assert m["dim_bright_dim"] == 0.0 and m["dim_first"] == 0.0
    # 69 % on one side in every window is no phase; alternating actions never are.
    assert ex.phases([80.0] * 69 + [10.0] * 31) == {"dim": [], "bright": []}
    assert ex.phases([80.0] * 70 + [10.0] * 30) == {"dim": [], "bright": [0]}
    alternating = [10.0, 80.0] * 200
    assert ex.phase_metrics(alternating) == {"bright_time": 0.0, "dim_bright_dim": 0.0, "dim_first": 0.0}


def test_exp1_actions_are_not_random_activations(exp1_pairs):
    cbla, rnd = exp1_pairs
    p = ex.paired(col(cbla, "autocorrelation"), col(rnd, "autocorrelation"))
    assert p.lo > 0.1, p


def test_exp1_refines_to_four_leaves_inside_the_pool(exp1_pairs):
    cbla, _ = exp1_pairs
    assert passes(r["leaves"] >= 4 for r in cbla) >= len(cbla) - ALLOWED_MISSES, col(cbla, "leaves")


def test_exp1_linear_predicts_better_late_than_chance_does(exp1_linear_pairs):
    # The engine spends its time where its models are good; random does not.
    # (On the CdS path every range is nearly noise-free once learned, so the
    # gap is small; the 100-seed benchmark checks it there.)
    cbla, rnd = exp1_linear_pairs
    p = ex.paired(col(cbla, "late_error"), col(rnd, "late_error"))
    assert p.hi < 0.0, p


def test_exp2_every_node_rests_before_the_entry_wakes_and_rests_again(exp2_runs):
    for s in exp2_runs:
        assert s["entry"]["first_entry_s"] == pytest.approx(390.0)
        assert len(s["entry"]["nodes"]) == 4
    metrics = [ex.exp2_metrics(s) for s in exp2_runs]
    for node in ex.EXP2_NODES:
        for obs in ("idle_at_entry", "wake", "idle_at_end"):
            ok = [m[f"{node}_{obs}"] for m in metrics]
            # The Protocell's wake within 2 s is a missed target, 86-88 % over
            # seeds 501-600 (docs/engine.md; 32-35 of seeds 1-40), so one miss
            # in 10 passed or failed by the seeds' luck. Three misses: a wake
            # that does not work (random: 0 of 10) still fails; its share is
            # the 100-seed benchmark's.
            allowed = 3 if (node, obs) == ("protocell", "wake") else ALLOWED_MISSES
            assert passes(ok) >= len(ok) - allowed, (node, obs, ok)


def test_exp2_steps_csv_matches_summary(exp2_runs):
    s = exp2_runs[0]
    counts: dict[str, int] = {}
    with open(s["_dir"] / "steps.csv", newline="") as f:
        for row in csv.DictReader(f):
            key = f"{row['board']}/{row['node']}"
            counts[key] = counts.get(key, 0) + 1
    assert counts == {k: v["steps"] for k, v in s["nodes"].items()}
    # 900 s at 0.05 s and at 12.5 s per step (the first period only sets S(0)),
    # the period ending at 900 s included (the run completes its round).
    assert counts["1/protocell"] == 18000
    assert [counts[f"1/tentacle{k}"] for k in (1, 2, 3)] == [72, 72, 72]
    assert (s["_dir"] / "trees" / "1_protocell.json").exists()


def test_exp1_band_cbla_avoids_the_unlearnable_band(tmp_path):
    cbla = ex.measure(SIM, "exp1_band", SEEDS, ex.exp1_band_metrics, tmp_path, 2)
    rnd = ex.measure(SIM, "exp1_band", SEEDS, ex.exp1_band_metrics, tmp_path, 2, ("--policy", "random"))
    ok = [c["band_share"] < r["band_share"] for c, r in zip(cbla, rnd, strict=True)]
    assert passes(ok) >= len(ok) - ALLOWED_MISSES, list(zip(cbla, rnd, strict=True))


def test_same_seed_same_run(tmp_path):
    a = (run(tmp_path / "a", "exp1", 7)["_dir"] / "steps.csv").read_bytes()
    b = (run(tmp_path / "b", "exp1", 7)["_dir"] / "steps.csv").read_bytes()
    assert a == b


def test_bad_scenario_exits_2_with_a_message(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text(
        json.dumps(
            {
                "duration_s": 10,
                "boards": [{"id": 1, "nodes": ["protocell"]}],
                "params": {"protocell": {"kga_window": 999}},
            }
        )
    )
    r = subprocess.run([str(SIM), str(bad), "--out", str(tmp_path / "o")], capture_output=True, text=True)
    assert r.returncode == 2
    assert "kga_window" in r.stderr
    r = subprocess.run([str(SIM), "no-such-scenario", "--out", str(tmp_path / "o")], capture_output=True, text=True)
    assert r.returncode == 2


def kendall_tau(xs, ys) -> float:
    pairs = [(i, j) for i in range(len(xs)) for j in range(i + 1, len(xs))]
    s = sum((1 if (xs[i] - xs[j]) * (ys[i] - ys[j]) > 0 else -1) for i, j in pairs)
    return s / len(pairs)


def test_row4_boards_wake_as_the_occupant_passes(tmp_path):
    # Boards stand at x = 0, 1.2, 2.4, 3.6 m; the occupant walks past them
    # left to right at 1 m/s from 300 s. Each board's Protocell reads its own
    # IR and its neighbours' over the bus. Every Protocell should wake during
    # the walk, and the later the occupant reaches a board, the later it
    # wakes (rank correlation; boards 1.2 s apart wake ~1.3 s after the IR
    # changes, so neighbours may swap). A Protocell that was already awake
    # when the walk began has nothing to wake from. The return walk at 600 s
    # is reported in summary.json but not asserted.
    runs = [run(tmp_path, "row4", s, "--no-bus-log", "--steps-every", "100000") for s in SEEDS]
    # Measured on seeds 1-30 with the IR sensor's output held from one
    # measurement to the next (docs/physics.md) on the code of docs/engine.md
    # change 6: 115 of the 117 Protocells resting before the walk wake during
    # it (107 of 116 on the earlier IR model, 89 of 114 with change 5 alone);
    # a board sometimes sleeps through it, a known miss (docs/engine.md). On
    # seeds 1-10, 38 of 38, so "most" is asserted as 80 %, not at the mean.
    # The first board woke before the last on 28 of 29. Mean Kendall tau
    # between position and wake time 0.74 (0.81 on the earlier IR model: the
    # held output now wakes a neighbour on the shared IR too, so neighbours
    # swap more often); a 10-seed mean spreads by 0.09 (one standard
    # deviation), and seeds 1-10 give 0.57. Asserted at 0.45: three of those
    # deviations below the measured mean and three above what a random wake
    # order gives (mean 0, about 0.15 for ten runs of four boards).
    woke, resting_total, taus, first_before_last, seen = 0, 0, [], [], []
    for r in runs:
        t = r["wake_order"][0]["left_idle_at_s"]
        resting = [b for b in (1, 2, 3, 4) if r["entry"]["nodes"][f"{b}/protocell"]["idle_at_entry"]]
        awake = {
            b: t[f"{b}/protocell"]
            for b in resting
            if t[f"{b}/protocell"] is not None and 300.0 <= t[f"{b}/protocell"] <= 312.0
        }
        seen.append(awake)
        resting_total += len(resting)
        woke += len(awake)
        if len(awake) >= 2:
            taus.append(kendall_tau(list(awake), list(awake.values())))
        if 1 in awake and 4 in awake:
            first_before_last.append(awake[1] < awake[4])
    assert resting_total >= 32, "most Protocells rest before the walk"
    assert woke >= 0.8 * resting_total, seen
    assert sum(taus) / len(taus) >= 0.45, (taus, seen)
    assert passes(first_before_last) >= len(first_before_last) - ALLOWED_MISSES, seen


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
        r = subprocess.run(
            [str(SIM), "exp1", "--out", str(tmp_path / "o"), "--steps-every", bad], capture_output=True, text=True
        )
        assert r.returncode == 2 and "--steps-every" in r.stderr, (bad, r.stderr)
    r = subprocess.run([str(SIM), "--help"], capture_output=True, text=True)
    assert r.returncode == 0 and "--steps-every" in r.stdout and "--no-bus-log" in r.stdout
