"""`cbla plot` (wraps cbla.plot, the simulator team's figure code) and
`cbla sim` (wraps the cbla-sim binary)."""
from __future__ import annotations

import csv
import json
import os
import subprocess
import tempfile
from pathlib import Path

from cbla.busio import EXIT_FILE, NODE_NAMES, CliError


def build_dir() -> Path:
    return Path(os.environ.get("CBLA_BUILD_DIR", Path(__file__).resolve().parents[2] / "build" / "native"))


def sim_binary() -> Path:
    """cbla-sim is built at the top of the build dir (RUNTIME_OUTPUT_DIRECTORY)."""
    for p in (build_dir() / "cbla-sim", build_dir() / "firmware" / "sim" / "app" / "cbla-sim"):
        if p.exists():
            return p
    return build_dir() / "cbla-sim"


# steps.csv of a cbla-sim run folder (firmware/sim/app/sim.cpp): the same
# table is rebuilt from decoded StepTelemetry so plot.py reads both alike.
# Columns the bus does not carry (applied_m, explored, stale) stay empty.
STEPS_COLUMNS = ("t", "board", "node", "step", "m0", "applied_m", "idle", "region", "error", "mean_error",
                 "action_value", "best_action_value", "reward", "epsilon", "region_count", "explored", "stale",
                 "s0", "s1", "s2", "s3", "s4")


def node_name(index: int) -> str:
    return NODE_NAMES[index] if 0 <= index < len(NODE_NAMES) else f"node{index}"


def telemetry_rows(records) -> list[dict]:
    rows = []
    for rec in records:
        if rec["kind"] != "step_telemetry":
            continue
        m = rec["message"]
        s = m.get("s", [])
        mm = m.get("m", [])
        row = {"t": float(m.get("t_ms", 0)) / 1000.0, "board": rec["source"], "node": node_name(int(m.get("node", 0))),
               "step": m.get("step", 0), "m0": mm[0] if mm else "", "applied_m": "",
               "idle": 1 if m.get("idle") else 0, "region": m.get("region", 0)}
        for k in ("error", "mean_error", "action_value", "best_action_value", "reward", "epsilon", "region_count"):
            row[k] = m.get(k, 0)
        row.update({"explored": "", "stale": ""})
        for i in range(5):
            row[f"s{i}"] = s[i] if i < len(s) else ""
        rows.append(row)
    return rows


def recording_to_run(path: Path, run_dir: Path) -> Path:
    """Writes steps.csv (+ a minimal summary.json) from a recording's telemetry."""
    from cbla.logging_ import iter_records
    rows = telemetry_rows(iter_records(path))
    if not rows:
        raise CliError(EXIT_FILE, f"{path}: no step telemetry in this recording")
    run_dir.mkdir(parents=True, exist_ok=True)
    with open(run_dir / "steps.csv", "w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=list(STEPS_COLUMNS))
        w.writeheader()
        w.writerows(rows)
    boards = sorted({r["board"] for r in rows})
    (run_dir / "summary.json").write_text(json.dumps({"source": str(path), "boards": boards,
                                                      "steps": len(rows)}), encoding="utf-8")
    return run_dir


def _call_plot(run_dir: Path, out: Path, entries: list[float] | None) -> None:
    from cbla import plot  # matplotlib is imported only when plotting
    try:
        plot.plot_run(run_dir, out, entries=entries)
    except ValueError as e:
        raise CliError(EXIT_FILE, str(e)) from None


def run_plot(source: Path, out: Path, entries: list[float] | None = None) -> int:
    if not source.exists():
        raise CliError(EXIT_FILE, f"{source}: no such file or folder")
    out.mkdir(parents=True, exist_ok=True)
    if source.is_dir():
        if not (source / "steps.csv").exists():
            raise CliError(EXIT_FILE, f"{source}: not a run folder (no steps.csv)")
        _call_plot(source, out, entries)
    else:
        with tempfile.TemporaryDirectory() as tmp:
            run = recording_to_run(source, Path(tmp) / "run")
            _call_plot(run, out, entries)
    print(f"figures in {out}")
    return 0


def run_sim(args: list[str]) -> int:
    exe = sim_binary()
    if not exe.exists():
        raise CliError(EXIT_FILE, f"{exe} not built (set CBLA_BUILD_DIR or build the native tree)")
    try:
        return subprocess.call([str(exe), *args])
    except KeyboardInterrupt:
        return 130
