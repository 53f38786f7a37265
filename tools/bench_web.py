"""`cbla web` under the load of a big bus: the real simulator (a row of 78
clusters, generated here with engine defaults, `--realtime --socketcand`;
126 is the most boards a cbla-sim scenario takes), the real `cbla web` and a
headless Chromium showing the page.

Prints `name=value unit` lines:
  web_bus_frames_per_s            frames/s the server heard during the window
  web_server_cpu_pct              server process CPU (user+system, % of one core)
  web_server_cpu_pct_per_kfps     that per 1,000 frames/s
  web_page_latency_ms_mean/_p95/_max
                                  newest frame heard by the server -> the page has drawn the
                                  update holding it (the page is updated every --push-interval,
                                  so a frame waits up to that long more)
usage: python tools/bench_web.py BUILD_DIR [--boards 78] [--seconds 20]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "host" / "tests"))
from test_cli_support import free_port, stop, wait_port  # noqa: E402
from web_support import WebServer, chrome, wait_for  # noqa: E402


def row_scenario(n: int, duration_s: float) -> dict:
    """n clusters 1.2 m apart, each reading its neighbours' IR; engine defaults."""
    boards = []
    for i in range(n):
        bid = i + 1
        boards.append(
            {
                "id": bid,
                "position": [round(1.2 * i, 3), 0],
                "facing_deg": 90,
                "nodes": ["protocell", "tentacle", "tentacle", "tentacle"],
                "neighbours": [b for b in (bid - 1, bid + 1) if 1 <= b <= n],
            }
        )
    return {
        "name": f"row{n}",
        "description": f"{n} clusters in a row (web benchmark)",
        "duration_s": duration_s,
        "seed": 1,
        "idle": True,
        "boards": boards,
        "occupants": [{"walk_past": {"start_s": 5, "from": [-1.5, 0.6], "to": [1.2 * n + 1.5, 0.6], "speed_mps": 1.0}}],
        "bus": {"enabled": True, "bitrate": 1000000},
    }


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def frames_heard(base: str) -> int:
    with urllib.request.urlopen(base + "/api/state", timeout=10) as r:
        return json.loads(r.read())["bus"]["frames"]


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("build", type=Path)
    ap.add_argument("--boards", type=int, default=78, help="clusters in the row (cbla-sim: at most 126)")
    ap.add_argument("--seconds", type=float, default=20.0)
    args = ap.parse_args()
    sim_bin = args.build / "cbla-sim"
    with tempfile.TemporaryDirectory(prefix="cbla-bench-web-") as tmp:
        tmp = Path(tmp)
        sc = tmp / "row.json"
        sc.write_text(json.dumps(row_scenario(args.boards, args.seconds + 60)))
        port = free_port()
        sim = subprocess.Popen(
            [
                str(sim_bin),
                str(sc),
                "--out",
                str(tmp / "run"),
                "--realtime",
                "--quiet",
                "--no-bus-log",
                "--socketcand",
                f"127.0.0.1:{port}",
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        web = driver = None
        try:
            wait_port(port, sim)
            web = WebServer(port, "--layout", str(sc))
            driver = chrome(tmp, width=1600, height=1000)
            driver.get(web.base + "/")
            wait_for(
                lambda: (
                    driver.execute_script("return document.querySelectorAll('.board:not(.not-heard)').length")
                    == args.boards
                ),
                30,
                message="every board on the page",
            )
            time.sleep(3.0)  # warm-up: every node row built, charts drawn once
            driver.execute_script("window.cblaStats.latencyMs = []")
            c0, f0, t0 = cpu_seconds(web.proc.pid), frames_heard(web.base), time.monotonic()
            time.sleep(args.seconds)
            c1, f1, t1 = cpu_seconds(web.proc.pid), frames_heard(web.base), time.monotonic()
            lat = sorted(driver.execute_script("return window.cblaStats.latencyMs"))
        finally:
            if driver is not None:
                driver.quit()
            if web is not None:
                web.stop()
            stop(sim)
    fps = (f1 - f0) / (t1 - t0)
    cpu = 100.0 * (c1 - c0) / (t1 - t0)
    print(f"web_bus_frames_per_s={fps:.0f} frames/s ({args.boards} boards)")
    print(f"web_server_cpu_pct={cpu:.1f} %")
    print(f"web_server_cpu_pct_per_kfps={cpu / (fps / 1000.0):.2f} % per 1000 frames/s")
    print(f"web_page_latency_ms_mean={statistics.fmean(lat):.1f} ms ({len(lat)} updates)")
    print(f"web_page_latency_ms_p95={lat[int(0.95 * (len(lat) - 1))]:.1f} ms")
    print(f"web_page_latency_ms_max={lat[-1]:.1f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
