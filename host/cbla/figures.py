"""Figures of a cbla-sim run folder (steps.csv + summary.json), drawn with
matplotlib in the style of the paper's Figures 9-13 (`cbla plot` calls
plot_run; a recording is first turned into a run folder, cbla.plot).

Figures (PNG):
  actions.png       action M(t) against time, one panel per node, idle shaded
  mean_error.png    mean prediction error <e> of each region against time
  action_value.png  action value of each region against time
  fig13.png         the paper's Figure 13 panel: the nodes of one cluster,
                    action value per region, idle markers beneath each
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.ticker import FixedLocator, NullLocator  # noqa: E402

from cbla.errors import RunFolderError  # noqa: E402
from cbla.records import NODE_NAMES  # noqa: E402

M_LABEL = {"protocell": "LED duty (%)"}


def _f(v, default=np.nan):
    try:
        return float(v)
    except (TypeError, ValueError):
        return default


def load_steps(run_dir: Path) -> dict:
    """{(board, node): {column: np.array}} from steps.csv."""
    path = Path(run_dir) / "steps.csv"
    if not path.exists():
        raise RunFolderError(f"{path}: not found (is {run_dir} a run folder?)")
    cols = ("t", "t_select", "m0", "idle", "region", "mean_error", "action_value", "region_count", "error")
    series: dict = {}
    with open(path, newline="", encoding="utf-8") as f:
        for row in csv.DictReader(f):
            key = (str(row.get("board", "")), row.get("node", ""))
            d = series.setdefault(key, {c: [] for c in cols})
            for c in cols:
                d[c].append(_f(row.get(c)))
    out = {}
    for key, d in series.items():
        a = {c: np.asarray(v, dtype=float) for c, v in d.items()}
        if np.all(np.isnan(a["t_select"])):
            a["t_select"] = a["t"]
        out[key] = a
    return out


def _order(keys):
    def k(key):
        board, node = key
        b = int(board) if board.isdigit() else 0
        n = NODE_NAMES.index(node) if node in NODE_NAMES else 99
        return (b, n, node)

    return sorted(keys, key=k)


def _idle_spans(t, idle):
    spans, start = [], None
    for ti, on in zip(t, idle, strict=True):
        if on > 0.5 and start is None:
            start = ti
        elif on <= 0.5 and start is not None:
            spans.append((start, ti))
            start = None
    if start is not None and len(t):
        spans.append((start, t[-1]))
    return spans


def _entries(run_dir: Path):
    try:
        s = json.loads((Path(run_dir) / "summary.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return []
    return [o["enter_s"] for o in s.get("occupants", []) if o.get("enter_s") is not None]


def _symlog(ax, linthresh):
    """Symmetric log scale with ticks at 0 and at ±10^k outside the linear band only,
    so no labels pile up around 0."""
    ax.set_yscale("symlog", linthresh=linthresh)
    decades = [10.0**k for k in range(0, 7) if 10.0**k >= linthresh]
    ax.yaxis.set_major_locator(FixedLocator(sorted([-d for d in decades] + [0.0] + decades)))
    ax.yaxis.set_minor_locator(NullLocator())


def _per_region(ax, d, column, ylabel):
    regions = sorted({int(r) for r in d["region"] if not np.isnan(r)})
    # tab20 comes in dark/light pairs: the ten dark hues first, then the light ones.
    cmap = plt.get_cmap("tab20")
    for i, r in enumerate(regions):
        sel = d["region"] == r
        ax.plot(
            d["t"][sel],
            d[column][sel],
            ".",
            ms=2 if sel.sum() > 200 else 4,
            color=cmap((2 * i) % 20 + (i // 10) % 2),
            label=f"region {r}",
        )
    ax.set_ylabel(ylabel)
    if 0 < len(regions) <= 12:
        ax.legend(fontsize=6, markerscale=3, loc="upper right", ncol=2)


def _mark_entries(ax, entries):
    for e in entries:
        ax.axvline(e, color="k", ls="--", lw=0.8)


def plot_run(run_dir, out=None, entries=None) -> list[Path]:
    """Draws the figures of a run folder into `out` (default RUN/figures).
    `entries`: times (s) to mark as a person entering; default: the
    occupants in summary.json (a recording has none)."""
    run_dir = Path(run_dir)
    out = Path(out) if out else run_dir / "figures"
    out.mkdir(parents=True, exist_ok=True)
    data = load_steps(run_dir)
    keys = _order(data.keys())
    if not keys:
        raise RunFolderError(f"{run_dir}: no steps to plot")
    entries = _entries(run_dir) if entries is None else list(entries)
    written = []

    # Action against time.
    fig, axes = plt.subplots(len(keys), 1, figsize=(10, 1.8 * len(keys) + 0.6), sharex=True, squeeze=False)
    for ax, key in zip(axes[:, 0], keys, strict=True):
        d = data[key]
        ax.plot(d["t_select"], d["m0"], ".", ms=1.5 if len(d["t"]) > 500 else 4, color="tab:blue")
        for a, b in _idle_spans(d["t_select"], d["idle"]):
            ax.axvspan(a, b, color="0.85", lw=0)
        _mark_entries(ax, entries)
        ax.set_ylabel(M_LABEL.get(key[1], "motion"), fontsize=8)
        ax.set_title(f"board {key[0]} {key[1]}: action (grey = idle)", fontsize=9)
    axes[-1, 0].set_xlabel("time (s)")
    fig.tight_layout()
    p = out / "actions.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    written.append(p)

    for column, name, label in (
        ("mean_error", "mean_error.png", "mean error <e>"),
        ("action_value", "action_value.png", "action value"),
    ):
        fig, axes = plt.subplots(len(keys), 1, figsize=(10, 1.9 * len(keys) + 0.6), sharex=True, squeeze=False)
        for ax, key in zip(axes[:, 0], keys, strict=True):
            _per_region(ax, data[key], column, label)
            _mark_entries(ax, entries)
            ax.set_title(f"board {key[0]} {key[1]}: {label} per region", fontsize=9)
            _symlog(ax, 10 if column == "mean_error" else 5)
        axes[-1, 0].set_xlabel("time (s)")
        fig.tight_layout()
        p = out / name
        fig.savefig(p, dpi=110)
        plt.close(fig)
        written.append(p)

    # Figure 13: the nodes of one cluster (first board), value per region + idle strip.
    b0 = keys[0][0]
    cluster = [k for k in keys if k[0] == b0]
    heights = []
    for _ in cluster:
        heights += [4, 0.5]
    fig, axes = plt.subplots(
        len(heights),
        1,
        figsize=(10, 2.0 * len(cluster) + 0.8),
        sharex=True,
        gridspec_kw={"height_ratios": heights},
        squeeze=False,
    )
    for i, key in enumerate(cluster):
        ax, strip = axes[2 * i, 0], axes[2 * i + 1, 0]
        _per_region(ax, data[key], "action_value", "action value")
        _symlog(ax, 5)
        _mark_entries(ax, entries)
        ax.set_title(f"{key[1]}", fontsize=9, loc="left")
        d = data[key]
        for a, b in _idle_spans(d["t_select"], d["idle"]):
            strip.axvspan(a, b, color="tab:red", lw=0)
        _mark_entries(strip, entries)
        strip.set_yticks([])
        strip.set_ylabel("idle", rotation=0, fontsize=7, labelpad=12)
    axes[-1, 0].set_xlabel("time (s)")
    entered = "; dashed = person enters" if entries else ""
    fig.suptitle(f"board {b0}: action value per region, idle periods (red){entered}", fontsize=10)
    fig.tight_layout()
    p = out / "fig13.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    written.append(p)
    return written
