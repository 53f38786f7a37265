"""`cbla plot`: the figures of a cbla-sim run folder, or of a bus recording
whose StepTelemetry is first turned into the same steps.csv (cbla.figures
draws both alike)."""

from __future__ import annotations

import csv
import json
import tempfile
from pathlib import Path

from cbla.errors import RecordingError, RunFolderError
from cbla.records import node_name

# steps.csv of a cbla-sim run folder (firmware/sim/app/sim.cpp): the same
# table is rebuilt from decoded StepTelemetry so cbla.figures reads both alike.
# Columns the bus does not carry (applied_m, explored, stale) stay empty.
STEPS_COLUMNS = (
    "t",
    "board",
    "node",
    "step",
    "m0",
    "applied_m",
    "idle",
    "region",
    "error",
    "mean_error",
    "action_value",
    "best_action_value",
    "reward",
    "epsilon",
    "region_count",
    "explored",
    "stale",
    "s0",
    "s1",
    "s2",
    "s3",
    "s4",
)


def telemetry_rows(records) -> list[dict]:
    rows = []
    for rec in records:
        if rec["kind"] != "step_telemetry":
            continue
        m = rec["message"]
        s = m.get("s", [])
        mm = m.get("m", [])
        row = {
            # The recording's clock, one for every board (each board's t_ms is its own uptime).
            "t": float(rec["timestamp"]),
            "board": rec["source"],
            "node": node_name(int(m.get("node", 0))),
            "step": m.get("step", 0),
            "m0": mm[0] if mm else "",
            "applied_m": "",
            "idle": 1 if m.get("idle") else 0,
            "region": m.get("region", 0),
        }
        for k in ("error", "mean_error", "action_value", "best_action_value", "reward", "epsilon", "region_count"):
            row[k] = m.get(k, 0)
        row.update({"explored": "", "stale": ""})
        for i in range(5):
            row[f"s{i}"] = s[i] if i < len(s) else ""
        rows.append(row)
    return rows


def recording_to_run(path: Path, run_dir: Path) -> Path:
    """Writes steps.csv (+ a minimal summary.json) from a recording's telemetry."""
    from cbla.logging_ import CLOCK_NOTE, iter_records

    rows = telemetry_rows(iter_records(path))
    if not rows:
        raise RecordingError(f"{path}: no step telemetry in this recording")
    from cbla.outputs import replaced_atomically  # planted links are replaced, never followed

    with replaced_atomically(run_dir / "steps.csv") as f:
        w = csv.DictWriter(f, fieldnames=list(STEPS_COLUMNS))
        w.writeheader()
        w.writerows(rows)
    boards = sorted({r["board"] for r in rows})
    with replaced_atomically(run_dir / "summary.json") as f:
        f.write(json.dumps({"source": str(path), "boards": boards, "steps": len(rows), "clock": CLOCK_NOTE}))
    return run_dir


def _draw(run_dir: Path, out: Path, entries: list[float] | None) -> None:
    from cbla import figures  # matplotlib is imported only when plotting

    try:
        figures.plot_run(run_dir, out, entries=entries)
    except ValueError as e:  # what matplotlib or numpy make of data they cannot draw
        raise RunFolderError(str(e)) from None


def run_plot(source: Path, out: Path, entries: list[float] | None = None) -> None:
    if not source.exists():
        raise RunFolderError(f"{source}: no such file or folder")
    out.mkdir(parents=True, exist_ok=True)
    if source.is_dir():
        if not (source / "steps.csv").exists():
            raise RunFolderError(f"{source}: not a run folder (no steps.csv)")
        _draw(source, out, entries)
    else:
        with tempfile.TemporaryDirectory() as tmp:
            run = recording_to_run(source, Path(tmp) / "run")
            _draw(run, out, entries)
    print(f"figures in {out}")
