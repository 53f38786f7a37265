#!/usr/bin/env python3
"""Draws when every node rests, with and without virtual inputs, for docs and README.

Runs the real simulator twice on one seed, `--virtual-inputs off` and `on`,
and draws each node's idle periods against time, one row per node, the two
runs one above the other; the dashed line is the scenario's event (exp3: the
room's light switched up; row4_stand: the person's entry).

    python tools/plot_virtual_inputs.py --build-dir build/native --scenario exp3 --seed 501 \\
        --out docs/images/exp3_virtual_inputs.png

The PNG is written beside --out and renamed over it once whole (a crash
leaves the previous image); a link at --out is refused. Exit 7: the PNG
cannot be written.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

from cbla.errors import OutputFileError
from cbla.outputs import save_png


def run(sim: Path, scenario: str, seed: int, vi: str, out: Path) -> dict:
    r = subprocess.run(
        [str(sim), scenario, "--out", str(out), "--seed", str(seed), "--quiet", "--virtual-inputs", vi, "--no-bus-log"],
        capture_output=True,
        text=True,
    )
    if r.returncode != 0:
        raise RuntimeError(f"cbla-sim {scenario} --seed {seed} --virtual-inputs {vi}: {r.stderr.strip()}")
    return json.loads((out / "summary.json").read_text())


def event(summary: dict) -> tuple[float, str] | None:
    if summary.get("light_events"):
        e = summary["light_events"][0]
        return e["at_s"], f"room light switched to {e['room_lux']:g} lux"
    if summary.get("occupants"):
        return summary["occupants"][0]["enter_s"], "person enters"
    return None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--build-dir", type=Path, default=Path("build/native"), help="CMake build folder (default: %(default)s)"
    )
    ap.add_argument("--scenario", default="exp3", help="scenario name or file (default: %(default)s)")
    ap.add_argument("--seed", type=int, default=501, help="run seed (default: %(default)s)")
    ap.add_argument("--out", type=Path, required=True, help="PNG file to write")
    a = ap.parse_args(argv)
    sim = a.build_dir / "cbla-sim"
    if not sim.is_file():
        print(f"plot_virtual_inputs: {sim} not found; build it with `cmake --build {a.build_dir} --target cbla-sim`")
        return 2
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    with tempfile.TemporaryDirectory() as tmp:
        runs = [(vi, run(sim, a.scenario, a.seed, vi, Path(tmp) / vi)) for vi in ("off", "on")]
    nodes = list(runs[0][1]["nodes"])
    fig, axes = plt.subplots(2, 1, figsize=(10, max(4.5, 1.6 + 0.3 * len(nodes) * 2)), sharex=True)
    for ax, (vi, s) in zip(axes, runs, strict=True):
        for row, key in enumerate(nodes):
            y = len(nodes) - 1 - row
            spans = [(a0, b0 - a0) for a0, b0 in s["nodes"][key]["idle_intervals"]]
            colour = "tab:blue" if key.endswith("protocell") else "tab:green"
            ax.broken_barh(spans, (y - 0.35, 0.7), color=colour)
        ax.set_yticks(range(len(nodes)))
        ax.set_yticklabels(list(reversed(nodes)), fontsize=7)
        ax.set_xlim(0, s["duration_s"])
        ax.grid(axis="x", alpha=0.3)
        ax.set_title(f"virtual inputs {vi}", fontsize=9, loc="left")
        ev = event(s)
        if ev is not None:
            ax.axvline(ev[0], color="red", linestyle="--")
    axes[-1].set_xlabel("time (s)")
    handles = [
        Patch(color="tab:blue", label="Protocell idle"),
        Patch(color="tab:green", label="Tentacle idle"),
    ]
    ev = event(runs[0][1])
    if ev is not None:
        handles.append(plt.Line2D([0], [0], color="red", linestyle="--", label=f"{ev[1]} ({ev[0]:g} s)"))
    fig.legend(handles=handles, fontsize=7, loc="upper center", bbox_to_anchor=(0.5, 0.955), ncol=3)
    fig.suptitle(
        f"Idle periods per node, with and without virtual inputs: scenario {runs[0][1]['scenario']}, "
        f"seed {a.seed}, policy {runs[0][1]['policy']}",
        fontsize=10,
    )
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 0.92))
    try:
        save_png(fig, a.out, refuse_links=True, dpi=110)
    except OutputFileError as e:
        print(f"plot_virtual_inputs: {e}", file=sys.stderr)
        return 7
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
