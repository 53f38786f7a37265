"""The observations of the paper's experiments, read from cbla-sim summaries.

Each check takes one run's ``summary.json`` (as a dict) and returns one bool
per observation, so the test suite (10 fixed seeds) and the benchmark (many
fresh seeds) judge runs the same way.

    python -m cbla.experiments --seeds 101-200     # share of runs per check
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DEFAULT_SIM = ROOT / "build" / "native" / "cbla-sim"


def protocell(summary: dict) -> dict:
    return summary["nodes"]["1/protocell"]


def lowest_led_leaf(node: dict) -> tuple[dict, dict]:
    """(statistics of the final leaf whose steps had the lowest mean LED duty, leaves by id)."""
    leaves = {leaf["id"]: leaf for leaf in node["leaves"]}
    stats = [r for r in node["region_stats"] if r["id"] in leaves and r["steps"] >= 20]
    if not stats:
        raise ValueError("no final leaf with at least 20 steps")
    return min(stats, key=lambda r: r["mean_m"]), leaves


def exp1_checks(summary: dict) -> dict[str, bool]:
    """Figures 10-12: the action rises, >= 2 regions, the dimmest region is best predicted and its value falls."""
    n = protocell(summary)
    low, leaves = lowest_led_leaf(n)
    return {
        "rise": n["mean_action_first_quarter"] < n["mean_action_second_half"],
        "regions": n["region_count"] >= 3,  # a root and at least two leaves
        "dimmest_best": leaves[low["id"]]["mean_error"] <= min(leaf["mean_error"] for leaf in leaves.values()),
        "value_falls": low["action_value_first_fifth"] > low["action_value_last_fifth"],
    }


def exp2_checks(summary: dict, wake_within_s: float = 60.0, together_s: float = 25.0) -> dict[str, bool]:
    """Figure 13: all idle before the entry, all wake within a minute and together, all idle at the end."""
    entry = summary["entry"]["first_entry_s"]
    nodes = summary["entry"]["nodes"].values()
    exits = [v["left_idle_at_s"] for v in nodes]
    woke = all(x is not None and entry <= x <= entry + wake_within_s for x in exits)
    return {
        "idle_at_entry": all(v["idle_at_entry"] for v in nodes),
        "wake": woke,
        "together": woke and max(exits) - min(exits) <= together_s,
        "idle_at_end": all(v["idle_at_end"] for v in nodes),
    }


def run_sim(sim: Path, scenario: str, seed: int, out: Path, *extra: str, timeout_s: float = 600.0) -> dict:
    """Runs cbla-sim into `out` and returns its summary.json."""
    r = subprocess.run([str(sim), scenario, "--out", str(out), "--seed", str(seed), "--quiet", *extra],
                       capture_output=True, text=True, timeout=timeout_s)
    if r.returncode != 0:
        raise RuntimeError(f"cbla-sim {scenario} --seed {seed} failed: {r.stderr.strip()}")
    return json.loads((out / "summary.json").read_text())


def seed_range(text: str) -> range:
    try:
        lo, _, hi = text.partition("-")
        r = range(int(lo), int(hi or lo) + 1)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected N or N-M, got {text!r}") from None
    if len(r) == 0 or r.start < 0:
        raise argparse.ArgumentTypeError(f"empty or negative seed range {text!r}")
    return r


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m cbla.experiments",
                                 description="Share of seeds on which each observation of the paper's "
                                             "experiments holds; prints `name=value unit` lines.")
    ap.add_argument("--seeds", type=seed_range, default=seed_range("101-200"), help="N-M (default 101-200)")
    ap.add_argument("--sim", type=Path, default=DEFAULT_SIM, help=f"cbla-sim binary (default {DEFAULT_SIM})")
    ap.add_argument("--only", choices=("exp1", "exp1_band", "exp2"), action="append",
                    help="limit to these experiments (repeatable; default all)")
    a = ap.parse_args(argv)
    if not a.sim.exists():
        print(f"{a.sim} not found: build first (make build)", file=sys.stderr)
        return 2
    only = a.only or ["exp1", "exp1_band", "exp2"]
    seeds = a.seeds
    n = len(seeds)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        if "exp1" in only:
            counts: dict[str, int] = {}
            gap = 0.0
            for s in seeds:
                summary = run_sim(a.sim, "exp1", s, out)
                for k, ok in exp1_checks(summary).items():
                    counts[k] = counts.get(k, 0) + ok
                p = protocell(summary)
                gap += p["mean_action_second_half"] - p["mean_action_first_quarter"]
            for k, c in counts.items():
                print(f"exp1_{k}_seeds={c}/{n} seeds")
            print(f"exp1_mean_rise_pct={gap / n:.1f} % duty (second half minus first quarter)")
        if "exp1_band" in only:
            fewer = 0
            for s in seeds:
                c = protocell(run_sim(a.sim, "exp1_band", s, out))["band_fraction"]
                r = protocell(run_sim(a.sim, "exp1_band", s, out, "--policy", "random"))["band_fraction"]
                fewer += c < r
            print(f"exp1_band_cbla_below_random_seeds={fewer}/{n} seeds")
        if "exp2" in only:
            counts = {}
            for s in seeds:
                for k, ok in exp2_checks(run_sim(a.sim, "exp2", s, out)).items():
                    counts[k] = counts.get(k, 0) + ok
            for k, c in counts.items():
                print(f"exp2_{k}_seeds={c}/{n} seeds")
    return 0


if __name__ == "__main__":
    sys.exit(main())
