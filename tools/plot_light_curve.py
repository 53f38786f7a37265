#!/usr/bin/env python3
"""Draws the Protocell light path's response for docs/physics.md.

Runs the simulator's own model (the `light_curve` program of a CMake build)
for the default CdS-divider path and for the linear path, and draws the
reading against LED duty (mean and +/- 1 sigma band) and the standard
deviation of one reading against duty.

    python tools/plot_light_curve.py --build-dir build/native --out docs/images/light_path.png

The PNG is written beside --out and renamed over it once whole (a crash
leaves the previous image); a link at --out is refused. Exit 7: the PNG
cannot be written.
"""

from __future__ import annotations

import argparse
import csv
import io
import subprocess
import sys
from pathlib import Path

from cbla.errors import OutputFileError
from cbla.outputs import save_png


def curve(program: Path, *extra: str) -> list[dict[str, float]]:
    out = subprocess.run([str(program), "--step", "2", "--samples", "5000", *extra], check=True, capture_output=True)
    return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(io.StringIO(out.stdout.decode()))]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--build-dir", type=Path, default=Path("build/native"), help="CMake build folder (default: %(default)s)"
    )
    ap.add_argument("--out", type=Path, required=True, help="PNG file to write")
    a = ap.parse_args(argv)
    program = a.build_dir / "firmware/sim/tools/light_curve"
    if not program.is_file():
        print(
            f"plot_light_curve: {program} not found; build it with `cmake --build {a.build_dir} --target light_curve`",
            file=sys.stderr,
        )
        return 2
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = [
        ("CdS divider (default)", "tab:blue", curve(program)),
        ("linear (linear_response)", "tab:orange", curve(program, "--linear")),
    ]
    fig, (ax, ax_sd) = plt.subplots(1, 2, figsize=(10, 4.2))
    for label, colour, rows in paths:
        d = [r["duty_pct"] for r in rows]
        mean = [r["mean_counts"] for r in rows]
        sd = [r["sd_counts"] for r in rows]
        ax.plot(d, mean, color=colour, label=f"{label}: mean")
        ax.fill_between(
            d,
            [m - s for m, s in zip(mean, sd, strict=True)],
            [m + s for m, s in zip(mean, sd, strict=True)],
            color=colour,
            alpha=0.3,
            label=f"{label}: mean ± 1 σ",
        )
        ax_sd.plot(d, sd, color=colour, label=label)
    for axis in (ax, ax_sd):
        axis.axvline(90, color="grey", linestyle=":", label="LED safety cap (90 % duty)")
        axis.set_xlabel("LED PWM duty (%)")
        axis.set_xlim(0, 100)
        axis.grid(alpha=0.3)
    ax.set_ylabel("light sensor reading (12-bit ADC counts)")
    ax.set_ylim(0, 4095)
    ax.set_title("Reading against duty")
    ax_sd.set_ylabel("σ of one reading (counts)")
    ax_sd.set_yscale("log")
    ax_sd.set_title("Noise of one reading")
    ax.legend(fontsize=7, loc="upper left")
    ax_sd.legend(fontsize=7, loc="upper left")
    fig.suptitle(
        "Protocell light path (simulator model, room light held still, 5000 readings per duty, seed 1)", fontsize=10
    )
    fig.tight_layout()
    try:
        save_png(fig, a.out, refuse_links=True, dpi=110)
    except OutputFileError as e:
        print(f"plot_light_curve: {e}", file=sys.stderr)
        return 7
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
