"""What a frame held for `cbla web`'s log download costs in memory.

A LiveView keeping --keep-frames N (default 300 000) is fed N frames of a
busy bus of 8 boards (heartbeats and step telemetry of all four nodes, framed
by the project's own transfer layer, decoded as the server decodes them);
the memory the whole view holds then (Python's allocations, tracemalloc, and
the process's resident set) is divided by N.

Prints `name=value unit` lines:
  web_bytes_per_held_frame      Python allocations of the view / frames held
  web_rss_bytes_per_held_frame  growth of the resident set / frames held
  web_frames_per_s_into_view    how fast the reader thread's work goes (on_frame)
usage: python tools/bench_web_memory.py [--frames 300000]
"""

from __future__ import annotations

import argparse
import gc
import os
import sys
import time
import tracemalloc
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "host"))

import can  # noqa: E402

import cbla.bus as cb  # noqa: E402
from cbla.bus import pb  # noqa: E402
from cbla.web.state import LiveView  # noqa: E402


def rss_bytes() -> int:
    return int(Path("/proc/self/statm").read_text().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def bus_frames(n: int) -> list[can.Message]:
    """n frames of 8 boards: per board and 50 ms step a telemetry transfer of
    each node, a heartbeat a second."""
    out: list[can.Message] = []
    t = 0.0
    step = 0
    tids: dict[tuple[int, int], int] = {}
    while len(out) < n:
        step += 1
        t += 0.05
        for board in range(1, 9):
            msgs = [
                pb.StepTelemetry(node=k, step=step, t_ms=int(t * 1000), s=[0.1 * k, 0.5], m=[0.25], error=0.01)
                for k in range(4)
            ]
            if step % 20 == 0:
                msgs.append(pb.Heartbeat(uptime_s=int(t), engine_mode=[1, 1, 2, 2]))
            for m in msgs:
                key = (board, cb.kind_of(m))
                tid = tids.get(key, 0)
                tids[key] = (tid + 1) % 32
                for f in cb.message_frames(m, board, 0, tid):
                    out.append(can.Message(timestamp=t, arbitration_id=f.id, is_extended_id=True, data=f.data))
    return out[:n]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=300_000, help="frames held (the view's --keep-frames)")
    a = ap.parse_args()
    frames = bus_frames(a.frames)
    gc.collect()
    tracemalloc.start()
    traced0, rss0 = tracemalloc.get_traced_memory()[0], rss_bytes()
    view = LiveView(keep_frames=a.frames)
    for m in frames:
        view.on_frame(m)
    gc.collect()
    traced1, rss1 = tracemalloc.get_traced_memory()[0], rss_bytes()
    tracemalloc.stop()
    held = len(view.history)
    assert held == a.frames, (held, a.frames)
    print(f"web_bytes_per_held_frame={(traced1 - traced0) / held:.1f} B ({held} frames held, tracemalloc)")
    print(f"web_rss_bytes_per_held_frame={(rss1 - rss0) / held:.1f} B (resident set growth)")
    del view
    view = LiveView(keep_frames=a.frames)  # again, without tracemalloc's cost
    t0 = time.perf_counter()
    for m in frames:
        view.on_frame(m)
    elapsed = time.perf_counter() - t0
    print(f"web_frames_per_s_into_view={held / elapsed:.0f} frames/s (decoded and held)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
