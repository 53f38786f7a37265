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
from cbla.outputs import save_png  # noqa: E402
from cbla.records import NODE_NAMES  # noqa: E402

M_LABEL = {"protocell": "LED duty (%)"}
# A Tentacle's actions M = 0..3 (firmware/lib/board/src/nodes.cpp).
TENTACLE_ACTIONS = ("rest", "left", "right", "centre")
IDLE_COLOUR = "0.85"
ENTRY_COLOUR, ENTRY_LINE, ENTRY_WIDTH = "k", "--", 0.8
# Multi-board runs: one set of figures per board (files *_board<N>.png), each
# as tall as one board's; no figure grows with the number of boards.
MAX_LEGEND_REGIONS = 12
DPI = 110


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


def _summary(run_dir: Path) -> dict:
    try:
        s = json.loads((Path(run_dir) / "summary.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return s if isinstance(s, dict) else {}


def _entries(run_dir: Path):
    s = _summary(run_dir)
    return [o["enter_s"] for o in s.get("occupants", []) if o.get("enter_s") is not None]


def run_title(summary: dict) -> str:
    """What every figure's title says the run was: scenario, seed, policy (a
    recording: its file; those are not on the bus)."""
    if "scenario" in summary:
        return f"{summary['scenario']} · seed {summary.get('seed', '?')} · policy {summary.get('policy', 'cbla')}"
    source = Path(str(summary.get("source", "recording"))).name
    return f"recording {source} (scenario, seed and policy are not on the bus)"


def time_label(summary: dict) -> str:
    """The clock of the run's times, stated on every figure."""
    if "clock" in summary:  # a recording (cbla.logging_.CLOCK_NOTE)
        return "time (s since the recording's first frame, host clock)"
    return "time (s, simulated)"


def _symlog(ax, linthresh, nonnegative=False):
    """Symmetric log scale with ticks at 0 and at ±10^k outside the linear band only,
    so no labels pile up around 0; a quantity that is never negative (an error)
    gets no negative ticks and starts at 0."""
    ax.set_yscale("symlog", linthresh=linthresh)
    decades = [10.0**k for k in range(0, 7) if 10.0**k >= linthresh]
    ticks = [0.0] + decades if nonnegative else sorted([-d for d in decades] + [0.0] + decades)
    ax.yaxis.set_major_locator(FixedLocator(ticks))
    ax.yaxis.set_minor_locator(NullLocator())
    if nonnegative:
        top = max((float(np.nanmax(line.get_ydata())) for line in ax.get_lines() if len(line.get_ydata())), default=1.0)
        ax.set_ylim(0.0, max(top, linthresh) * 2.0 if np.isfinite(top) else None)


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
    return regions


def _legend(ax, regions: list[int], entries, idle: bool) -> None:
    """Every mark of the panel in its legend: regions (or how many), idle, the entry line."""
    handles, labels = ax.get_legend_handles_labels()
    if len(regions) > MAX_LEGEND_REGIONS:
        handles = [plt.Line2D([], [], ls="", marker=".", color="0.4")]
        labels = [f"{len(regions)} regions, one colour each"]
    if idle:
        handles.append(plt.Rectangle((0, 0), 1, 1, color=IDLE_COLOUR))
        labels.append("idle")
    if entries:
        handles.append(plt.Line2D([], [], color=ENTRY_COLOUR, ls=ENTRY_LINE, lw=ENTRY_WIDTH))
        labels.append("person enters")
    if handles:
        ax.legend(handles, labels, fontsize=6, markerscale=3, loc="upper right", ncol=2)


def _mark_entries(ax, entries):
    for e in entries:
        ax.axvline(e, color=ENTRY_COLOUR, ls=ENTRY_LINE, lw=ENTRY_WIDTH)


def _action_axis(ax, node: str) -> None:
    if node.startswith("tentacle"):
        ax.set_yticks(range(len(TENTACLE_ACTIONS)))
        ax.set_yticklabels(TENTACLE_ACTIONS, fontsize=7)
        ax.set_ylim(-0.5, len(TENTACLE_ACTIONS) - 0.5)
        ax.set_ylabel("action", fontsize=8)
    else:
        ax.set_ylabel(M_LABEL.get(node, "action"), fontsize=8)


def plot_run(run_dir, out=None, entries=None) -> list[Path]:
    """Draws the figures of a run folder into `out` (default RUN/figures).
    `entries`: times (s) to mark as a person entering; default: the
    occupants in summary.json (a recording has none). One board: actions.png,
    mean_error.png, action_value.png, fig13.png; several: the same per board,
    named *_board<N>.png."""
    run_dir = Path(run_dir)
    out = Path(out) if out else run_dir / "figures"
    out.mkdir(parents=True, exist_ok=True)
    data = load_steps(run_dir)
    keys = _order(data.keys())
    if not keys:
        raise RunFolderError(f"{run_dir}: no steps to plot")
    entries = _entries(run_dir) if entries is None else list(entries)
    written = []
    for name, fig in draw_run(data, keys, _summary(run_dir), entries):
        p = out / f"{name}.png"
        try:
            save_png(fig, p, dpi=DPI, metadata={"Title": fig.get_suptitle()})
        finally:
            plt.close(fig)
        written.append(p)
    return written


def draw_run(data, keys, summary: dict, entries) -> list[tuple[str, plt.Figure]]:
    """The figures of a run as (file name without .png, figure): one set for
    one board, a set per board (names *_board<N>) for several."""
    boards = list(dict.fromkeys(k[0] for k in keys))
    figs = []
    for board in boards:
        suffix = "" if len(boards) == 1 else f"_board{board}"
        for name, fig in _board_figures(data, [k for k in keys if k[0] == board], board, summary, entries):
            figs.append((name + suffix, fig))
    return figs


def _board_figures(data, keys, board, summary, entries) -> list[tuple[str, plt.Figure]]:
    title = run_title(summary)
    xlabel = time_label(summary)
    written: list[tuple[str, plt.Figure]] = []

    def save(fig, name):
        fig.tight_layout()
        written.append((name, fig))

    # Action against time.
    fig, axes = plt.subplots(len(keys), 1, figsize=(10, 1.8 * len(keys) + 0.9), sharex=True, squeeze=False)
    for ax, key in zip(axes[:, 0], keys, strict=True):
        d = data[key]
        ax.plot(d["t_select"], d["m0"], ".", ms=1.5 if len(d["t"]) > 500 else 4, color="tab:blue", label="action")
        spans = _idle_spans(d["t_select"], d["idle"])
        for a, b in spans:
            ax.axvspan(a, b, color=IDLE_COLOUR, lw=0)
        _mark_entries(ax, entries)
        _action_axis(ax, key[1])
        _legend(ax, [], entries, bool(spans))
        ax.set_title(f"board {key[0]} {key[1]}: action M(t)", fontsize=9)
    axes[-1, 0].set_xlabel(xlabel)
    fig.suptitle(title, fontsize=10)
    save(fig, "actions")

    for column, name, label in (
        ("mean_error", "mean_error", "mean error <e> (counts, RMS over S)"),
        ("action_value", "action_value", "action value (counts)"),
    ):
        fig, axes = plt.subplots(len(keys), 1, figsize=(10, 1.9 * len(keys) + 0.9), sharex=True, squeeze=False)
        for ax, key in zip(axes[:, 0], keys, strict=True):
            regions = _per_region(ax, data[key], column, label)
            _mark_entries(ax, entries)
            ax.set_title(f"board {key[0]} {key[1]}: {label} per region", fontsize=9)
            _symlog(ax, 10 if column == "mean_error" else 5, nonnegative=column == "mean_error")
            _legend(ax, regions, entries, False)
        axes[-1, 0].set_xlabel(xlabel)
        fig.suptitle(title, fontsize=10)
        save(fig, name)

    # Figure 13: the nodes of one cluster, value per region + idle strip.
    heights = []
    for _ in keys:
        heights += [4, 0.5]
    fig, axes = plt.subplots(
        len(heights),
        1,
        figsize=(10, 2.0 * len(keys) + 1.0),
        sharex=True,
        gridspec_kw={"height_ratios": heights},
        squeeze=False,
    )
    for i, key in enumerate(keys):
        ax, strip = axes[2 * i, 0], axes[2 * i + 1, 0]
        regions = _per_region(ax, data[key], "action_value", "action value (counts)")
        _symlog(ax, 5)
        _mark_entries(ax, entries)
        _legend(ax, regions, entries, False)
        ax.set_title(f"{key[1]}", fontsize=9, loc="left")
        d = data[key]
        for a, b in _idle_spans(d["t_select"], d["idle"]):
            strip.axvspan(a, b, color="tab:red", lw=0)
        _mark_entries(strip, entries)
        strip.set_yticks([])
        strip.set_ylabel("idle", rotation=0, fontsize=7, labelpad=12)
    axes[-1, 0].set_xlabel(xlabel)
    fig.suptitle(f"{title}\nboard {board}: action value per region, idle periods (red strips)", fontsize=10)
    save(fig, "fig13")
    return written
