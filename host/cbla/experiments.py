"""The observations of the paper's experiments, measured against the random policy.

Every observation is measured on runs of the real ``cbla-sim`` with the CBLA
policy and with ``--policy random`` on the same seeds, so a pattern that
chance alone produces cannot pass for curiosity. The test suite (10 fixed
seeds) and the benchmark (100 fresh seeds) judge runs with the same functions.

    python -m cbla.experiments --build-dir build/native --scenarios scenarios --seeds 101-200
                                                   # name=value unit lines

Observations (paper Figures 9-13):

- exp1 (a lone Protocell): share of first-quarter actions below 50 % duty
  (the dim, predictable range first); rise = mean action of the second half
  minus the first quarter (then the brighter range); lag-1 autocorrelation
  of M (the paper's "non-random activations"); mean prediction error over
  the last quarter; leaves formed; the dimmest leaf's action value falls.
- exp1_band: share of steps spent in an unlearnable band of LED values.
- exp2 (one cluster): per node, whether it was idle at the entry, left idle
  within its budget (Protocell 2 s, Tentacles 3 of their 12.5 s periods) and
  is idle again at the end, for entries at four phases of the Tentacle
  period and for a person standing on the IR axis from 0.4 to 1.0 m.
- exp3 (one cluster, the room's light switched up; docs/simulator.md):
  paired with and without virtual inputs on the same seeds (not against
  random): whether the Tentacles idle when the Protocell leaves idle follow
  it within 3 of their periods (with) or stay idle (without), and the cost,
  the time until every node rests after a cold start; without a target,
  how often an idle Tentacle leaves idle after its siblings change their
  motions, and how far the Protocell's wake moves cluster_activity.
- row4_stand (four clusters in a row, a person in front of board 1 only):
  paired with and without virtual inputs, per board, whether its Protocell
  idle at the entry leaves idle within 60 s and how long it takes, and the
  farthest board (from board 1) that does.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import subprocess
import sys
import tempfile
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

from cbla.errors import CblaError, ScenarioNotFound
from cbla.simulator import find_simulator

# The folder of scenario files, as cbla-sim itself finds it when given a name.
SCENARIOS_ENV = "CBLA_SCENARIOS"

PROTOCELL = "1/protocell"
PROTOCELL_PERIOD_S = 0.05
TENTACLE_PERIOD_S = 12.5
PROTOCELL_WAKE_BUDGET_S = 2.0
TENTACLE_WAKE_BUDGET_PERIODS = 3
# exp2 variants: entry phases within the Tentacle period, and surface
# distances of a person on the IR axis.
ENTRY_PHASES = (0.0, 0.25, 0.5, 0.75)
DISTANCES_M = (0.4, 0.6, 0.8, 1.0, 1.2)
PROTOCELL_STEP_PHASES = (0.25, 0.75)  # entries between two Protocell samples
OFF_AXIS = ((0.6, 10.0), (1.0, 10.0))  # (surface distance m, bearing deg): inside the 15 deg cone
SHARE_TARGET = 0.95


# --------------------------------------------------------------- running


def run_sim(sim: Path, scenario: str | Path, seed: int, out: Path, *extra: str, timeout_s: float = 600.0) -> dict:
    """Runs cbla-sim into `out` and returns its summary.json."""
    r = subprocess.run(
        [str(sim), str(scenario), "--out", str(out), "--seed", str(seed), "--quiet", *extra],
        capture_output=True,
        text=True,
        timeout=timeout_s,
    )
    if r.returncode != 0:
        raise RuntimeError(f"cbla-sim {scenario} --seed {seed} failed: {r.stderr.strip()}")
    return json.loads((out / "summary.json").read_text())


def protocell(summary: dict) -> dict:
    return summary["nodes"][PROTOCELL]


def node_steps(run_dir: Path, node: str = "protocell", board: str = "1") -> list[dict[str, str]]:
    """Rows of steps.csv for one engine, in step order."""
    with (run_dir / "steps.csv").open(newline="") as f:
        return [row for row in csv.DictReader(f) if row["node"] == node and row["board"] == board]


# --------------------------------------------------------------- exp1


def lag1_autocorrelation(xs: Sequence[float]) -> float:
    n = len(xs)
    if n < 3:
        return 0.0
    mean = sum(xs) / n
    var = sum((x - mean) ** 2 for x in xs)
    if var == 0.0:
        return 0.0
    return sum((xs[i] - mean) * (xs[i + 1] - mean) for i in range(n - 1)) / var


PHASE_STEPS = 100  # a phase: this many consecutive steps ...
PHASE_SHARE = 0.7  # ... with at least this share of the actions on one side of
PHASE_SPLIT_DUTY = 50.0  # this duty (bright: >= 50 %, dim: below)


def phases(m: Sequence[float]) -> dict[str, list[int]]:
    """Start steps of every window of PHASE_STEPS steps that is a dim or a bright phase."""
    need = PHASE_SHARE * PHASE_STEPS
    out: dict[str, list[int]] = {"dim": [], "bright": []}
    if len(m) < PHASE_STEPS:
        return out
    bright = [1 if x >= PHASE_SPLIT_DUTY else 0 for x in m]
    count = sum(bright[:PHASE_STEPS])
    for start in range(len(m) - PHASE_STEPS + 1):
        if start:
            count += bright[start + PHASE_STEPS - 1] - bright[start - 1]
        if count >= need:
            out["bright"].append(start)
        if PHASE_STEPS - count >= need:
            out["dim"].append(start)
    return out


def phase_metrics(m: Sequence[float]) -> dict[str, float]:
    """bright_time, dim_bright_dim and dim_first of one run's actions (see docs/engine.md)."""
    ph = phases(m)
    dim, bright = ph["dim"], ph["bright"]
    covered = [False] * len(m)
    for start in bright:
        for i in range(start, start + PHASE_STEPS):
            covered[i] = True
    # dim -> bright -> dim: the earliest-ending choice at each stage is the
    # best one, so a greedy scan decides it.
    dbd = False
    if dim:
        b_after = [b for b in bright if b >= dim[0] + PHASE_STEPS]
        if b_after:
            dbd = any(d >= b_after[0] + PHASE_STEPS for d in dim)
    return {
        "bright_time": sum(covered) / len(m) if m else 0.0,
        "dim_bright_dim": float(dbd),
        "dim_first": float(bool(dim) and bool(bright) and dim[0] < bright[0]),
    }


def lowest_led_leaf(node: dict) -> dict:
    """Statistics of the final leaf whose steps had the lowest mean LED duty."""
    leaves = {leaf["id"] for leaf in node["leaves"]}
    stats = [r for r in node["region_stats"] if r["id"] in leaves and r["steps"] >= 20]
    if not stats:
        raise ValueError("no final leaf with at least 20 steps")
    return min(stats, key=lambda r: r["mean_m"])


def exp1_metrics(summary: dict, run_dir: Path) -> dict[str, float]:
    """One exp1 run's observations (numbers; the booleans as 0/1)."""
    rows = node_steps(run_dir)
    m = [float(r["applied_m"]) for r in rows]
    err = [float(r["error"]) for r in rows]
    n = len(m)
    q = max(1, n // 4)
    first, second_half, last = m[:q], m[n // 2 :], err[n - q :]
    node = protocell(summary)
    low = lowest_led_leaf(node)
    selected = [float(r["m0"]) for r in rows]
    return {
        **phase_metrics(selected),
        "early_low_share": sum(1 for x in first if x < 50.0) / len(first),
        "rise_pct": sum(second_half) / len(second_half) - sum(first) / len(first),
        "autocorrelation": lag1_autocorrelation(m),
        "late_error": sum(last) / len(last),
        "leaves": float(len(node["leaves"])),
        "dimmest_value_falls": float(low["action_value_first_fifth"] > low["action_value_last_fifth"]),
    }


def exp1_band_metrics(summary: dict, run_dir: Path) -> dict[str, float]:
    return {"band_share": protocell(summary)["band_fraction"]}


# --------------------------------------------------------------- exp2


@dataclass(frozen=True)
class Exp2Variant:
    name: str
    enter_s: float | None = None  # None: the scenario's own entry
    distance_m: float | None = None  # surface distance on the IR axis; None: the scenario's
    off_axis_deg: float = 0.0  # bearing of the person from the IR axis (with distance_m)


def load_exp2(scenarios_dir: Path | None) -> dict:
    """exp2.json from `scenarios_dir`, else from $CBLA_SCENARIOS."""
    folder = scenarios_dir or (Path(os.environ[SCENARIOS_ENV]) if os.environ.get(SCENARIOS_ENV) else None)
    if folder is None:
        raise ScenarioNotFound(
            f"exp2's variants need its scenario file: pass --scenarios DIR (the project's "
            f"scenarios/ folder) or set {SCENARIOS_ENV}=DIR"
        )
    path = folder / "exp2.json"
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as e:
        raise ScenarioNotFound(f"{path}: cannot read the exp2 scenario: {e}") from None


def exp2_variants(exp2: dict) -> list[Exp2Variant]:
    """Variants of the scenario `exp2` (its JSON, load_exp2)."""
    enter = exp2["occupants"][0]["enter_s"]
    grid = math.floor(enter / TENTACLE_PERIOD_S) * TENTACLE_PERIOD_S
    out = [Exp2Variant("exp2")]
    out += [Exp2Variant(f"exp2_phase{int(p * 100):02d}", enter_s=grid + p * TENTACLE_PERIOD_S) for p in ENTRY_PHASES]
    out += [
        Exp2Variant(f"exp2_step{int(p * 100):02d}", enter_s=grid + p * PROTOCELL_PERIOD_S)
        for p in PROTOCELL_STEP_PHASES
    ]
    out += [Exp2Variant(f"exp2_at{int(round(d * 100)):03d}cm", distance_m=d) for d in DISTANCES_M]
    out += [
        Exp2Variant(f"exp2_at{int(round(d * 100)):03d}cm_off{int(a)}deg", distance_m=d, off_axis_deg=a)
        for d, a in OFF_AXIS
    ]
    return out


def write_exp2_variant(v: Exp2Variant, exp2: dict, folder: Path) -> Path:
    """`exp2` with the entry moved in time or the person moved along the IR axis."""
    sc = json.loads(json.dumps(exp2))  # a deep copy: the caller's scenario stays as it is
    occ = sc["occupants"][0]
    board = sc["boards"][0]
    if v.enter_s is not None:
        occ["enter_s"] = v.enter_s
        occ["waypoints"] = [[v.enter_s, *wp[1:]] for wp in occ["waypoints"]]
    if v.distance_m is not None:
        heading = math.radians(board.get("facing_deg", 0.0) + v.off_axis_deg)
        x0, y0 = board["position"]
        r = v.distance_m + occ.get("radius_m", 0.2)
        occ["waypoints"] = [[occ["enter_s"], x0 + r * math.cos(heading), y0 + r * math.sin(heading)]]
    sc["name"] = v.name
    path = folder / f"{v.name}.json"
    path.write_text(json.dumps(sc))
    return path


def wake_budget_s(node: str) -> float:
    return PROTOCELL_WAKE_BUDGET_S if node.endswith("protocell") else TENTACLE_WAKE_BUDGET_PERIODS * TENTACLE_PERIOD_S


def node_period_s(node: str) -> float:
    return PROTOCELL_PERIOD_S if node.endswith("protocell") else TENTACLE_PERIOD_S


def exp2_metrics(summary: dict, run_dir: Path | None = None) -> dict[str, float]:
    """Per node: idle at entry, woke within budget, latency in own periods, idle at end."""
    entry = summary["entry"]["first_entry_s"]
    out: dict[str, float] = {}
    for key, v in summary["entry"]["nodes"].items():
        name = key.split("/", 1)[1]
        left = v["left_idle_at_s"]
        latency = (left - entry) if (v["idle_at_entry"] and left is not None) else math.inf
        out[f"{name}_idle_at_entry"] = float(v["idle_at_entry"])
        out[f"{name}_wake"] = float(latency <= wake_budget_s(key) + 1e-9)
        out[f"{name}_latency_periods"] = latency / node_period_s(key)
        out[f"{name}_idle_at_end"] = float(v["idle_at_end"])
    return out


# exp3: the light switched at the scenario's first light event.
EXP3_TENTACLES = ("tentacle1", "tentacle2", "tentacle3")


def _idle_interval_at(intervals: Sequence[Sequence[float]], t: float) -> tuple[float, float] | None:
    """The idle interval [a, b) holding time t, if any."""
    for a, b in intervals:
        if a <= t < b:
            return a, b
    return None


def first_rest_s(nodes: dict, until_s: float) -> float:
    """First time every node is idle at once (inf when not before `until_s`)."""
    starts = sorted(a for v in nodes.values() for a, _ in v["idle_intervals"] if a < until_s)
    for t in starts:
        if all(any(a <= t <= b for a, b in v["idle_intervals"]) for v in nodes.values()):
            return t
    return math.inf


def exp3_metrics(summary: dict, run_dir: Path | None = None) -> dict[str, float]:
    """The Protocell's wake after the light switch and what the Tentacles idle then do within 3 periods."""
    event = summary["light_events"][0]["at_s"]
    end = summary["duration_s"]
    nodes = summary["nodes"]
    p = _idle_interval_at(nodes[PROTOCELL]["idle_intervals"], event)
    p_wake = p[1] if p is not None and p[1] < end - 1e-6 else None
    out: dict[str, float] = {
        "protocell_idle_at_event": float(p is not None),
        "protocell_wake": float(p_wake is not None and p_wake - event <= PROTOCELL_WAKE_BUDGET_S + 1e-9),
    }
    idle = woke = 0
    budget = TENTACLE_WAKE_BUDGET_PERIODS * TENTACLE_PERIOD_S
    for t in EXP3_TENTACLES:
        key = f"1/{t}"
        if p_wake is None or key not in nodes:
            continue
        q = _idle_interval_at(nodes[key]["idle_intervals"], p_wake)
        if q is None:
            continue
        idle += 1
        if q[1] <= p_wake + budget + 1e-9 and q[1] < end - 1e-6:
            woke += 1
    out["tentacles_idle_at_wake"] = float(idle)
    out["tentacles_followed"] = float(woke)
    # A run counts as followed when the Protocell woke within its budget, at
    # least one Tentacle was idle then, and every idle one left idle within
    # the budget; as stayed when none of them did.
    ok = out["protocell_wake"] == 1.0 and idle > 0
    out["followed"] = float(ok and woke == idle)
    out["stayed"] = float(ok and woke == 0)
    rest = first_rest_s(nodes, event)
    out["rest_censored"] = float(not math.isfinite(rest))
    out["rest_s"] = rest if math.isfinite(rest) else event  # censored at the event
    if run_dir is not None and (run_dir / "steps.csv").exists():
        out.update(exp3_wake_causes(run_dir, event, p_wake))
    return out


# A Tentacle motion's share of its two SMA wires, as the board counts it in
# cluster_activity (firmware/lib/board: rest 0, left or right 0.5, centre 1).
WIRES_DRIVEN = {0: 0.0, 1: 0.5, 2: 0.5, 3: 1.0}
VIRTUAL_INPUT_FULL_SCALE = 4095.0


def exp3_wake_causes(run_dir: Path, event: float, p_wake: float | None) -> dict[str, float]:
    """What a Tentacle's cluster_activity carries, from the run's steps.csv.

    Before the light switch, over the periods in which a Tentacle was idle:
    those in which, or in the period before which, a sibling drove another
    share of its wires than in its previous period (a change of a sixth, one
    wire, or a third, both, of the input's scale) and the others, and in how
    many of each the Tentacle left idle at the period's end. After it,
    led_step_at_wake: how far the Protocell's wake moves the LED's part of
    cluster_activity (counts), its mean duty over the Tentacle period after
    the wake against the period before the switch: the cue a follower must
    notice, in the same units.
    A Tentacle's step row at t records the motion chosen at t_select, applied
    until t, and whether it was chosen in idle mode. `event` is the light
    switch's time, `p_wake` the Protocell's wake after it (None: none).
    """
    wires: dict[str, dict[float, float]] = {t: {} for t in EXP3_TENTACLES}
    idle: dict[str, dict[float, bool]] = {t: {} for t in EXP3_TENTACLES}
    duty: list[tuple[float, float]] = []
    with (run_dir / "steps.csv").open(newline="") as f:
        for row in csv.DictReader(f):
            if row["board"] != "1":
                continue
            if row["node"] in wires:
                at = round(float(row["t"]), 3)
                wires[row["node"]][at] = WIRES_DRIVEN[int(float(row["applied_m"]))]
                idle[row["node"]][at] = row["idle"] == "1"
            elif row["node"] == "protocell":
                duty.append((float(row["t_select"]), float(row["applied_m"])))
    present = [t for t in EXP3_TENTACLES if wires[t]]

    def changed(w: dict[float, float], end: float) -> bool:
        before = round(end - TENTACLE_PERIOD_S, 3)
        return end in w and before in w and w[end] != w[before]

    counts = dict.fromkeys(("idle_periods_sibling", "wakes_sibling", "idle_periods_quiet", "wakes_quiet"), 0.0)
    for t in present:
        for end, was_idle in idle[t].items():
            after = round(end + TENTACLE_PERIOD_S, 3)
            if not was_idle or end >= event - 1e-6 or after not in idle[t]:
                continue
            # The reward compares a period's error with the one before (a
            # Tentacle's KGA delay is one period), so a sibling's change in
            # either of the last two periods reaches this decision.
            sibling = any(
                changed(wires[s], end) or changed(wires[s], round(end - TENTACLE_PERIOD_S, 3))
                for s in present
                if s != t
            )
            kind = "sibling" if sibling else "quiet"
            counts[f"idle_periods_{kind}"] += 1
            counts[f"wakes_{kind}"] += float(not idle[t][after])
    out = {f"tentacle_{k}": v for k, v in counts.items()}
    # The mean over the nodes other than the Tentacle: the Protocell and its siblings.
    others = 1 + max(0, len(present) - 1)
    before_switch = [m for ts, m in duty if event - TENTACLE_PERIOD_S <= ts < event]
    after_wake = [m for ts, m in duty if p_wake is not None and p_wake <= ts < p_wake + TENTACLE_PERIOD_S]
    if before_switch and after_wake:
        step = (sum(after_wake) / len(after_wake) - sum(before_switch) / len(before_switch)) / 100.0
        out["led_step_at_wake"] = step * VIRTUAL_INPUT_FULL_SCALE / others
    return out


# --------------------------------------------------------------- statistics

# Two-sided 95 % quantiles of Student's t for 1..30 degrees of freedom.
_T975 = (
    12.706,
    4.303,
    3.182,
    2.776,
    2.571,
    2.447,
    2.365,
    2.306,
    2.262,
    2.228,
    2.201,
    2.179,
    2.160,
    2.145,
    2.131,
    2.120,
    2.110,
    2.101,
    2.093,
    2.086,
    2.080,
    2.074,
    2.069,
    2.064,
    2.060,
    2.056,
    2.052,
    2.048,
    2.045,
    2.042,
)


def t_quantile_975(dof: int) -> float:
    """Two-sided 95 % quantile of Student's t: the table to 30, then a Cornish-Fisher expansion (< 0.01 % off)."""
    if dof <= 0:
        return math.inf
    if dof <= len(_T975):
        return _T975[dof - 1]
    z = 1.959964
    g1 = (z**3 + z) / 4
    g2 = (5 * z**5 + 16 * z**3 + 3 * z) / 96
    g3 = (3 * z**7 + 19 * z**5 + 17 * z**3 - 15 * z) / 384
    return z + g1 / dof + g2 / dof**2 + g3 / dof**3


@dataclass(frozen=True)
class Paired:
    """CBLA and random on the same seeds: means and the paired difference with its 95 % interval."""

    cbla: float
    random: float
    diff: float
    lo: float
    hi: float
    n: int


def paired(cbla: Sequence[float], random: Sequence[float]) -> Paired:
    if len(cbla) != len(random) or not cbla:
        raise ValueError("paired samples must be equally long and non-empty")
    n = len(cbla)
    d = [a - b for a, b in zip(cbla, random, strict=True)]
    mean_d = sum(d) / n
    sd = math.sqrt(sum((x - mean_d) ** 2 for x in d) / (n - 1)) if n > 1 else math.inf
    half = t_quantile_975(n - 1) * sd / math.sqrt(n) if n > 1 else math.inf
    return Paired(sum(cbla) / n, sum(random) / n, mean_d, mean_d - half, mean_d + half, n)


# --------------------------------------------------------------- the report


@dataclass
class Check:
    name: str
    passed: bool
    target: str


class Report:
    """Collects `name=value unit` lines and the target checks."""

    def __init__(self, emit: Callable[[str], None] = print) -> None:
        self.emit = emit
        self.checks: list[Check] = []

    def value(self, name: str, value: float, unit: str) -> None:
        self.emit(f"{name}={value:.4g} {unit}".rstrip())

    def paired(self, name: str, p: Paired, unit: str) -> None:
        self.value(f"{name}_cbla", p.cbla, unit)
        self.value(f"{name}_random", p.random, unit)
        self.emit(f"{name}_diff={p.diff:+.4g} {unit} (95% CI {p.lo:+.4g} .. {p.hi:+.4g}, n={p.n})".replace("  ", " "))

    def share(self, name: str, hits: int, n: int) -> float:
        self.emit(f"{name}={hits}/{n} runs")
        return hits / n if n else 0.0

    def check(self, name: str, passed: bool, target: str) -> None:
        self.checks.append(Check(name, passed, target))
        self.emit(f"check_{name}={'met' if passed else 'MISSED'} (target: {target})")


def _parallel(jobs: int, fn: Callable, items: Iterable) -> list:
    with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        return list(pool.map(fn, items))


def measure(
    sim: Path,
    scenario: str | Path,
    seeds: Iterable[int],
    metrics: Callable[[dict, Path], dict[str, float]],
    tmp: Path,
    jobs: int,
    extra: Sequence[str] = (),
) -> list[dict[str, float]]:
    """One metrics dict per seed (in seed order), each run in its own folder."""
    tag = Path(str(scenario)).stem + "-" + ("-".join(e.strip("-") for e in extra) or "cbla")

    def one(seed: int) -> dict[str, float]:
        out = tmp / f"{tag}-{seed}"
        summary = run_sim(sim, scenario, seed, out, *extra)
        return metrics(summary, out)

    return _parallel(jobs, one, list(seeds))


def exp1_report(rep: Report, cbla: list[dict[str, float]], rnd: list[dict[str, float]], prefix: str = "exp1") -> None:
    def col(runs: list[dict[str, float]], k: str) -> list[float]:
        return [r[k] for r in runs]

    n = len(cbla)
    early = paired(col(cbla, "early_low_share"), col(rnd, "early_low_share"))
    rep.paired(f"{prefix}_early_low_share", early, "share")
    rep.check(f"{prefix}_early_low", early.lo > 0.0, "first-quarter share below 50 % duty above random, CI excludes 0")
    rise = paired(col(cbla, "rise_pct"), col(rnd, "rise_pct"))
    rep.paired(f"{prefix}_rise", rise, "% duty")
    ac = paired(col(cbla, "autocorrelation"), col(rnd, "autocorrelation"))
    rep.paired(f"{prefix}_autocorrelation", ac, "")
    rep.check(
        f"{prefix}_autocorrelation", ac.lo > 0.1, "lag-1 autocorrelation of M above random's by > 0.1, CI included"
    )
    err = paired(col(cbla, "late_error"), col(rnd, "late_error"))
    rep.paired(f"{prefix}_late_error", err, "counts")
    leaves = paired(col(cbla, "leaves"), col(rnd, "leaves"))
    rep.paired(f"{prefix}_leaves", leaves, "leaves")
    four = sum(1 for r in cbla if r["leaves"] >= 4)
    rep.share(f"{prefix}_four_leaves_cbla", four, n)
    rep.share(f"{prefix}_four_leaves_random", sum(1 for r in rnd if r["leaves"] >= 4), n)
    rep.check(f"{prefix}_refines", four >= SHARE_TARGET * n, ">= 4 leaves on >= 95 % of runs")
    bright = paired(col(cbla, "bright_time"), col(rnd, "bright_time"))
    rep.paired(f"{prefix}_bright_time", bright, "share")
    rep.check(f"{prefix}_bright_time", bright.cbla >= 0.15 and bright.lo > 0.0, "bright_time >= 0.15 and above random")
    dbd = int(sum(col(cbla, "dim_bright_dim")))
    rep.share(f"{prefix}_dim_bright_dim_cbla", dbd, n)
    rep.share(f"{prefix}_dim_bright_dim_random", int(sum(col(rnd, "dim_bright_dim"))), n)
    rep.check(f"{prefix}_dim_bright_dim", dbd >= 0.8 * n, "dim -> bright -> dim on >= 80 % of runs")
    first = int(sum(col(cbla, "dim_first")))
    rep.share(f"{prefix}_dim_first_cbla", first, n)
    rep.share(f"{prefix}_dim_first_random", int(sum(col(rnd, "dim_first"))), n)
    rep.check(
        f"{prefix}_dim_first", first >= 0.75 * n, "first dim phase before the first bright one on >= 75 % of runs"
    )
    rep.check(f"{prefix}_late_error", err.hi < 0.0, "last-quarter mean error below random, CI excludes 0")
    rep.share(f"{prefix}_dimmest_value_falls_cbla", int(sum(col(cbla, "dimmest_value_falls"))), n)
    rep.share(f"{prefix}_dimmest_value_falls_random", int(sum(col(rnd, "dimmest_value_falls"))), n)


def exp1_linear_report(rep: Report, cbla: list[dict[str, float]], rnd: list[dict[str, float]]) -> None:
    """exp1 on the linear light path: only the early dim preference and the non-random actions are targets."""
    early = paired([r["early_low_share"] for r in cbla], [r["early_low_share"] for r in rnd])
    rep.paired("exp1_linear_early_low_share", early, "share")
    rep.check(
        "exp1_linear_early_low", early.lo > 0.0, "first-quarter share below 50 % duty above random, CI excludes 0"
    )
    ac = paired([r["autocorrelation"] for r in cbla], [r["autocorrelation"] for r in rnd])
    rep.paired("exp1_linear_autocorrelation", ac, "")
    rep.check("exp1_linear_autocorrelation", ac.lo > 0.0, "lag-1 autocorrelation of M above random, CI excludes 0")
    bright = paired([r["bright_time"] for r in cbla], [r["bright_time"] for r in rnd])
    rep.paired("exp1_linear_bright_time", bright, "share")
    rep.share("exp1_linear_dim_bright_dim_cbla", int(sum(r["dim_bright_dim"] for r in cbla)), len(cbla))


def band_report(rep: Report, cbla: list[dict[str, float]], rnd: list[dict[str, float]]) -> None:
    n = len(cbla)
    p = paired([r["band_share"] for r in cbla], [r["band_share"] for r in rnd])
    rep.paired("exp1_band_share", p, "share")
    below = sum(1 for a, b in zip(cbla, rnd, strict=True) if a["band_share"] < b["band_share"])
    rep.share("exp1_band_cbla_below_random", below, n)
    rep.check("exp1_band", below >= SHARE_TARGET * n, "band share below random on >= 95 % of seeds")


EXP2_NODES = ("protocell", "tentacle1", "tentacle2", "tentacle3")


def exp2_report(
    rep: Report, variant: str, runs: list[dict[str, float]], rnd: list[dict[str, float]] | None = None
) -> None:
    n = len(runs)
    for node in EXP2_NODES:
        if f"{node}_wake" not in runs[0]:
            continue
        budget = "2 s" if node == "protocell" else f"{TENTACLE_WAKE_BUDGET_PERIODS} periods"
        for obs, target in (
            ("idle_at_entry", "idle at entry"),
            ("wake", f"leaves idle within {budget}"),
            ("idle_at_end", "idle at the end"),
        ):
            hits = int(sum(r[f"{node}_{obs}"] for r in runs))
            rep.share(f"{variant}_{node}_{obs}", hits, n)
            if rnd is not None:
                rep.share(f"{variant}_{node}_{obs}_random", int(sum(r[f"{node}_{obs}"] for r in rnd)), n)
            rep.check(f"{variant}_{node}_{obs}", hits >= SHARE_TARGET * n, f"{target} on >= 95 % of runs")
        lat = sorted(r[f"{node}_latency_periods"] for r in runs)
        finite = [x for x in lat if math.isfinite(x)]
        if finite:
            rep.value(f"{variant}_{node}_wake_latency_median", lat[len(lat) // 2], "periods")
            rep.value(f"{variant}_{node}_wake_latency_max", max(finite), "periods (of runs that woke)")


EXP3_SHARE_TARGET = 0.90
ROW_WAKE_WINDOW_S = 60.0
# The control: the same question asked 90 s before the entry, when nobody is
# there, gives each arm's rate of waking by itself within the window.
ROW_CONTROL_BEFORE_S = 90.0


def row_metrics(summary: dict, run_dir: Path | None = None) -> dict[str, float]:
    """Per board of the row: its Protocell idle at the entry, woke within the window, and the latency."""
    entry = summary["entry"]["first_entry_s"]
    end = summary["duration_s"]
    out: dict[str, float] = {}
    boards = sorted(int(k) for k in summary["boards"])
    for tag, t in (("", entry), ("control_", entry - ROW_CONTROL_BEFORE_S)):
        farthest = 0
        for b in boards:
            iv = summary["nodes"][f"{b}/protocell"]["idle_intervals"]
            q = _idle_interval_at(iv, t)
            woke = q is not None and q[1] <= t + ROW_WAKE_WINDOW_S and q[1] < end - 1e-6
            out[f"{tag}board{b}_idle_at_entry"] = float(q is not None)
            out[f"{tag}board{b}_woke"] = float(woke)
            out[f"{tag}board{b}_latency_s"] = (q[1] - t) if woke and q is not None else math.inf
            if woke:
                farthest = max(farthest, b - boards[0] + 1)
        out[f"{tag}farthest_woken"] = float(farthest)  # 1 = board 1 only, 0 = none
    return out


def row_report(rep: Report, with_vi: list[dict[str, float]], without: list[dict[str, float]]) -> None:
    """row4_stand paired: how far and how fast the wake spreads with and without virtual inputs."""
    n = len(with_vi)
    boards = sorted(int(k[5:].split("_")[0]) for k in with_vi[0] if k.startswith("board") and k.endswith("_woke"))
    for tag, what in (("", "entry"), ("control_", "control")):
        for arm, runs in (("with", with_vi), ("without", without)):
            for b in boards:
                k = f"{tag}board{b}"
                rep.share(f"row_{arm}_{k}_idle_at_{what}", int(sum(r[f"{k}_idle_at_entry"] for r in runs)), n)
                rep.share(f"row_{arm}_{k}_woke_within_60s", int(sum(r[f"{k}_woke"] for r in runs)), n)
                lat = sorted(r[f"{k}_latency_s"] for r in runs if math.isfinite(r[f"{k}_latency_s"]))
                if lat:
                    rep.value(f"row_{arm}_{k}_wake_latency_median", lat[len(lat) // 2], "s (of runs that woke)")
        far = paired([r[f"{tag}farthest_woken"] for r in with_vi], [r[f"{tag}farthest_woken"] for r in without])
        rep.emit(
            f"row_{tag}farthest_board_woken_with={far.cbla:.4g}, without={far.random:.4g}, "
            f"diff={far.diff:+.4g} boards (95% CI {far.lo:+.4g} .. {far.hi:+.4g}, n={far.n})"
        )


def exp3_report(rep: Report, with_vi: list[dict[str, float]], without: list[dict[str, float]]) -> None:
    """exp3 paired: the same seeds with and without virtual inputs."""
    n = len(with_vi)
    for arm, runs in (("with", with_vi), ("without", without)):
        rep.share(f"exp3_{arm}_protocell_idle_at_event", int(sum(r["protocell_idle_at_event"] for r in runs)), n)
        rep.share(f"exp3_{arm}_protocell_wake", int(sum(r["protocell_wake"] for r in runs)), n)
        rep.share(
            f"exp3_{arm}_runs_with_tentacles_idle_at_wake", sum(1 for r in runs if r["tentacles_idle_at_wake"] > 0), n
        )
        rep.value(
            f"exp3_{arm}_tentacles_idle_at_wake_mean", sum(r["tentacles_idle_at_wake"] for r in runs) / n, "tentacles"
        )
    followed = int(sum(r["followed"] for r in with_vi))
    rep.share("exp3_with_tentacles_follow", followed, n)
    rep.share("exp3_without_tentacles_follow", int(sum(r["followed"] for r in without)), n)
    rep.check(
        "exp3_with_follow",
        followed >= EXP3_SHARE_TARGET * n,
        "with virtual inputs the idle Tentacles leave idle within 3 periods of the Protocell on >= 90 % of runs",
    )
    stayed = int(sum(r["stayed"] for r in without))
    rep.share("exp3_without_tentacles_stay_idle", stayed, n)
    rep.share("exp3_with_tentacles_stay_idle", int(sum(r["stayed"] for r in with_vi)), n)
    rep.check(
        "exp3_without_stay",
        stayed >= EXP3_SHARE_TARGET * n,
        "without virtual inputs the idle Tentacles stay idle 3 periods after the Protocell wakes on >= 90 % of runs",
    )
    rest = paired([r["rest_s"] for r in with_vi], [r["rest_s"] for r in without])
    rep.emit(
        f"exp3_rest_after_cold_start_with={rest.cbla:.4g} s, without={rest.random:.4g} s, "
        f"diff={rest.diff:+.4g} s (95% CI {rest.lo:+.4g} .. {rest.hi:+.4g}, n={rest.n})"
    )
    rep.share("exp3_with_never_rested_before_event", int(sum(r["rest_censored"] for r in with_vi)), n)
    rep.share("exp3_without_never_rested_before_event", int(sum(r["rest_censored"] for r in without)), n)
    # What the Tentacles' cluster_activity carries (printed without a target).
    for arm, runs in (("with", with_vi), ("without", without)):
        counted = [r for r in runs if "tentacle_idle_periods_sibling" in r]
        if not counted:
            continue
        for kind, what in (
            ("sibling", "a sibling drove another share of its wires (then or one period before)"),
            ("quiet", "no sibling did"),
        ):
            periods = int(sum(r[f"tentacle_idle_periods_{kind}"] for r in counted))
            wakes = int(sum(r[f"tentacle_wakes_{kind}"] for r in counted))
            rep.emit(
                f"exp3_{arm}_idle_tentacle_leaves_idle_when_{kind}={wakes}/{periods} idle periods "
                f"({wakes / periods if periods else 0.0:.1%}) before the switch, in which {what} "
                f"(n={len(counted)} runs)"
            )
    steps = sorted(r["led_step_at_wake"] for r in with_vi if "led_step_at_wake" in r)
    if steps:
        rep.emit(
            f"exp3_led_step_in_cluster_activity_at_wake_median={steps[len(steps) // 2]:.4g} counts "
            f"(range {steps[0]:.4g} .. {steps[-1]:.4g}, n={len(steps)}); a sibling's one wire moves it by "
            f"{VIRTUAL_INPUT_FULL_SCALE / 6:.4g}, both by {VIRTUAL_INPUT_FULL_SCALE / 3:.4g}"
        )


def seed_range(text: str) -> range:
    try:
        lo, _, hi = text.partition("-")
        r = range(int(lo), int(hi or lo) + 1)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected N or N-M, got {text!r}") from None
    if len(r) == 0 or r.start < 0:
        raise argparse.ArgumentTypeError(f"empty or negative seed range {text!r}")
    return r


EXPERIMENTS = ("exp1", "exp1_linear", "exp1_band", "exp2", "exp3", "row4_stand")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m cbla.experiments",
        description="Runs the paper's experiments with CBLA and with the random policy on the same seeds and "
        "prints, per observation, both values and the paired difference with its 95 % interval, "
        "then whether each target is met (exp3: with and without virtual inputs on the same seeds). "
        "One `name=value unit` per line.",
    )
    ap.add_argument("--seeds", type=seed_range, default=seed_range("101-200"), help="N or N-M (default 101-200)")
    ap.add_argument(
        "--build-dir",
        type=Path,
        default=None,
        help="CMake build folder holding cbla-sim (default: $CBLA_BUILD_DIR, else cbla-sim on PATH)",
    )
    ap.add_argument(
        "--scenarios",
        type=Path,
        default=None,
        help=f"folder of the scenario files, for exp2's variants (default: ${SCENARIOS_ENV})",
    )
    ap.add_argument(
        "--only", choices=EXPERIMENTS, action="append", help="limit to these experiments (repeatable; default all)"
    )
    ap.add_argument("-j", "--jobs", type=int, default=os.cpu_count() or 1, help="simulator runs in parallel")
    ap.add_argument("--strict", action="store_true", help="exit 1 when a target is missed")
    a = ap.parse_args(argv)
    if a.jobs < 1:
        print("--jobs must be at least 1", file=sys.stderr)
        return 2
    only = a.only or list(EXPERIMENTS)
    try:
        sim = find_simulator(a.build_dir)
        exp2 = load_exp2(a.scenarios) if "exp2" in only else {}
    except CblaError as e:
        print(f"cbla.experiments: {e}", file=sys.stderr)
        return 2
    seeds = list(a.seeds)
    rep = Report(lambda line: print(line, flush=True))
    with tempfile.TemporaryDirectory() as tmpdir:
        tmp = Path(tmpdir)
        if "exp1" in only:
            c = measure(sim, "exp1", seeds, exp1_metrics, tmp, a.jobs)
            r = measure(sim, "exp1", seeds, exp1_metrics, tmp, a.jobs, ("--policy", "random"))
            exp1_report(rep, c, r)
        if "exp1_linear" in only:
            c = measure(sim, "exp1_linear", seeds, exp1_metrics, tmp, a.jobs)
            r = measure(sim, "exp1_linear", seeds, exp1_metrics, tmp, a.jobs, ("--policy", "random"))
            exp1_linear_report(rep, c, r)
        if "exp1_band" in only:
            c = measure(sim, "exp1_band", seeds, exp1_band_metrics, tmp, a.jobs)
            r = measure(sim, "exp1_band", seeds, exp1_band_metrics, tmp, a.jobs, ("--policy", "random"))
            band_report(rep, c, r)
        if "exp2" in only:
            fast = ("--no-bus-log", "--steps-every", "100000")
            for v in exp2_variants(exp2):
                path = write_exp2_variant(v, exp2, tmp)
                c = measure(sim, path, seeds, exp2_metrics, tmp, a.jobs, fast)
                baseline = None
                if v.name == "exp2":  # the random policy never idles: one baseline is enough
                    baseline = measure(sim, path, seeds, exp2_metrics, tmp, a.jobs, (*fast, "--policy", "random"))
                exp2_report(rep, v.name, c, baseline)
        if "exp3" in only:
            every_step = ("--no-bus-log",)  # the Tentacles' motions (exp3_wake_causes)
            on = measure(sim, "exp3", seeds, exp3_metrics, tmp, a.jobs, (*every_step, "--virtual-inputs", "on"))
            off = measure(sim, "exp3", seeds, exp3_metrics, tmp, a.jobs, (*every_step, "--virtual-inputs", "off"))
            exp3_report(rep, on, off)
        if "row4_stand" in only:
            fast = ("--no-bus-log", "--steps-every", "100000")
            on = measure(sim, "row4_stand", seeds, row_metrics, tmp, a.jobs, (*fast, "--virtual-inputs", "on"))
            off = measure(sim, "row4_stand", seeds, row_metrics, tmp, a.jobs, (*fast, "--virtual-inputs", "off"))
            row_report(rep, on, off)
    missed = [ch for ch in rep.checks if not ch.passed]
    print(f"targets_met={len(rep.checks) - len(missed)}/{len(rep.checks)} checks")
    return 1 if (a.strict and missed) else 0


if __name__ == "__main__":
    sys.exit(main())
