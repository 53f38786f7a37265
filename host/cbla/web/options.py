"""Settings of `cbla web` with their defaults and bounds, in one place: the
command line (cbla.cli) offers them, WebApp and LiveView default to them.
Kept free of heavy imports so `cbla --help` does not load the web stack."""

from __future__ import annotations

BIND = "127.0.0.1"
PORT = 8080
# Frames kept for the page's log download, about 55 bytes each (tools/bench_web_memory.py;
# cbla.web.frame_ring): 16 MB by default, about 2 min
# of a 64-board bus, 2 h of one board.
KEEP_FRAMES, MIN_KEEP_FRAMES = 300_000, 1000
PUSH_INTERVAL_S, MIN_PUSH_INTERVAL_S, MAX_PUSH_INTERVAL_S = 0.25, 0.05, 1.0
# Heartbeats come every 1 s: three missed ones mark a board stale.
STALE_AFTER_S = 3.0
# Extra tries of the page's TreeRequest (one fewer than `cbla tree`'s default).
TREE_RETRIES = 1

# A lost bus is opened again after RECONNECT_FIRST_S, then twice as long after
# every failed try, up to RECONNECT_MAX_S between tries.
RECONNECT_FIRST_S = 0.5
RECONNECT_MAX_S = 5.0
