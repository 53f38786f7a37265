"""What `cbla web` knows about the sculpture, built from every frame heard.

One `LiveView` is fed by the bus reader thread (`on_frame`) and read by the
web server (`snapshot`, `frames_since`). Frames are decoded with the
project's own decoder (cbla.records.Decoder, i.e. cbla.bus); tree dumps are
collected with cbla.tree.Dumps, whoever asked for them. Everything kept is
bounded: a trailing series per node, a ring of raw frames for the download.
"""

from __future__ import annotations

import json
import math
import queue
import threading
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

import can

from cbla.bus import ids
from cbla.bus.wire_tables import ADDRESSING, Addressing
from cbla.errors import FileError, LayoutFileError
from cbla.records import NODE_NAMES, Decoder, mode_name, node_name
from cbla.transport import BusOptions
from cbla.tree import Dumps
from cbla.web import options
from cbla.web.busload import frame_bits
from cbla.web.frame_ring import FrameRing

RATE_WINDOW_S = 1.0


def finite(v):
    """JSON has no NaN/inf: such a value is sent as null."""
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def json_safe(obj):
    """`obj` with every non-finite float replaced by None (the page parses
    strict JSON; a board's NaN must not break it)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    return obj


class NodeView:
    def __init__(self, index: int, series_len: int):
        self.index = index
        self.name = node_name(index)
        self.mode = "absent"  # from the heartbeat or, if newer, the telemetry's idle flag
        self.mode_at = -math.inf
        self.telemetry: dict | None = None
        # (seq, t, action_value, mean_error, action, idle): the trailing chart
        self.series: deque = deque(maxlen=series_len)

    def as_dict(self, since_seq: int) -> dict:
        tm = self.telemetry or {}
        m = tm.get("m") or []
        return {
            "index": self.index,
            "name": self.name,
            "mode": self.mode,
            "step": tm.get("step"),
            "action": finite(m[0]) if m else None,
            "action_value": finite(tm.get("action_value")),
            "mean_error": finite(tm.get("mean_error")),
            "region": tm.get("region"),
            "region_count": tm.get("region_count"),
            "points": [list(p[1:]) for p in self.series if p[0] > since_seq],
        }


class BoardView:
    def __init__(self, board_id: int, now: float):
        self.id = board_id
        self.first_heard = now
        self.last_heard = now
        self.heartbeat: dict | None = None
        self.heartbeat_at: float | None = None
        self.messages = 0
        self.nodes: dict[int, NodeView] = {}
        self.changed_seq = 0


# What only hosts send (ConfigGet, TreeRequest, InstallationSet ...): never a board's tile.
HOST_REQUESTS = {k.name.lower() for k, a in ADDRESSING.items() if a is Addressing.REQUEST}


class LiveView:
    """Thread-safe: the reader thread writes, request handlers read."""

    def __init__(
        self,
        bitrate: int = BusOptions.bitrate,
        keep_frames: int = options.KEEP_FRAMES,
        series_len: int = 240,
        host_id: int = BusOptions.host_id,
        clock=time.monotonic,
    ):
        self.bitrate = int(bitrate)
        self.host_id = host_id
        self.clock = clock
        self.t0 = clock()
        self.lock = threading.Lock()
        self.decoder = Decoder()
        self.boards: dict[int, BoardView] = {}
        self.series_len = series_len
        self.seq = 0
        self.frames_total = 0
        self.bits_total = 0
        self.window: deque = deque()  # (t, bits) of the last RATE_WINDOW_S
        self.window_bits = 0
        # every frame for the download, in flat arrays (29 bytes a frame,
        # cbla.web.frame_ring); the oldest fall out
        self.history = FrameRing(keep_frames)
        self.dumps = Dumps()
        self.latest_dump: dict[tuple[int, int], dict] = {}
        self.last_frame_t: float | None = None
        self.last_frame_wall: float | None = None
        self.bus_lost: str | None = None
        # Reconnection (cbla web reopens a lost bus with back-off): how many
        # times it came back, and when the next try is (view seconds).
        self.reconnects = 0
        self.next_try_t: float | None = None
        self.source = "bus"  # or "replay of FILE"
        self._waiters: list[tuple[Callable[[dict], bool], queue.Queue]] = []

    def now(self) -> float:
        return self.clock() - self.t0

    # ---------------------------------------------------------------- input
    def on_frame(self, msg: can.Message) -> None:
        t = self.now()
        wall = time.time()
        bits = frame_bits(int(msg.arbitration_id), bytes(msg.data[: msg.dlc])) if msg.is_extended_id else 0
        with self.lock:
            self.frames_total += 1
            self.bits_total += bits
            self.window.append((t, bits))
            self.window_bits += bits
            self._trim_window(t)
            self.history.append(t, msg.timestamp, msg.arbitration_id, msg.is_extended_id, msg.data)
            self.last_frame_t = t
            self.last_frame_wall = wall
            out = self.decoder.push(msg)
            if out is None:
                return
            m, rec = out
            self._apply(rec, t)
            waiters = [q for pred, q in self._waiters if pred(rec)]
        for q in waiters:
            q.put((m, rec))

    def _trim_window(self, t: float) -> None:
        while self.window and t - self.window[0][0] > RATE_WINDOW_S:
            self.window_bits -= self.window.popleft()[1]

    def _board(self, board_id: int, t: float) -> BoardView:
        b = self.boards.get(board_id)
        if b is None:
            b = self.boards[board_id] = BoardView(board_id, t)
        return b

    def _node(self, b: BoardView, index: int) -> NodeView | None:
        if not 0 <= index < len(NODE_NAMES):
            return None
        n = b.nodes.get(index)
        if n is None:
            n = b.nodes[index] = NodeView(index, self.series_len)
        return n

    def _apply(self, rec: dict, t: float) -> None:
        kind, src, m = rec["kind"], rec["source"], rec["message"]
        if not ids.MIN_NODE_ID <= src <= ids.MAX_NODE_ID or src == self.host_id:
            return  # requests of hosts (ours or another cbla) are not boards
        if kind in HOST_REQUESTS:
            return
        self.seq += 1
        b = self._board(src, t)
        b.last_heard = t
        b.messages += 1
        b.changed_seq = self.seq
        if kind == "heartbeat":
            b.heartbeat = m
            b.heartbeat_at = t
            for i, mode in enumerate(m.get("engine_mode", [])):
                name = mode_name(mode)
                n = b.nodes.get(i) if name == "absent" else self._node(b, i)
                if n is not None and t >= n.mode_at:
                    n.mode, n.mode_at = name, t
        elif kind == "step_telemetry":
            n = self._node(b, int(m.get("node", 0)))
            if n is None:
                return
            n.telemetry = m
            n.mode, n.mode_at = ("idle" if m.get("idle") else "active"), t
            acts = m.get("m") or [None]
            n.series.append(
                (
                    self.seq,
                    round(t, 3),
                    finite(m.get("action_value")),
                    finite(m.get("mean_error")),
                    finite(acts[0]),
                    1 if m.get("idle") else 0,
                )
            )
        elif kind == "tree_region":
            dump = self.dumps.add(rec)
            if dump is not None:
                dump["received_at"] = round(t, 3)
                self.latest_dump[(dump["board"], dump["node"])] = dump

    # ---------------------------------------------------------------- requests
    def add_waiter(self, predicate) -> queue.Queue:
        """Records for which `predicate(rec)` is true are put on the queue
        returned, from the reader thread, until remove_waiter."""
        q: queue.Queue = queue.Queue()
        with self.lock:
            self._waiters.append((predicate, q))
        return q

    def remove_waiter(self, q: queue.Queue) -> None:
        with self.lock:
            self._waiters = [w for w in self._waiters if w[1] is not q]

    def heard_boards(self) -> set[int]:
        with self.lock:
            return set(self.boards)

    # ---------------------------------------------------------------- output
    def bus_stats(self) -> dict:
        t = self.now()
        self._trim_window(t)
        c = self.decoder.rx.counters
        span = RATE_WINDOW_S if t >= RATE_WINDOW_S else max(t, 1e-3)
        return {
            "frames_per_s": round(len(self.window) / span, 1),
            "load_pct": round(100.0 * self.window_bits / span / self.bitrate, 3),
            "bitrate": self.bitrate,
            "frames": self.frames_total,
            "host_drops": c.dropped,
            "host_counters": {k: v for k, v in c.as_dict().items() if v},
            "last_frame_age_s": None if self.last_frame_t is None else round(t - self.last_frame_t, 3),
            "bus_lost": self.bus_lost,
            "state": "live" if self.bus_lost is None else ("reconnecting" if self.next_try_t is not None else "lost"),
            "reconnects": self.reconnects,
            "next_try_in_s": None if self.next_try_t is None else round(max(0.0, self.next_try_t - t), 1),
            "source": self.source,
        }

    def snapshot(self, since_seq: int = 0) -> dict:
        """Everything that changed after `since_seq` (0: everything), with the
        time base of the charts (seconds since the server started)."""
        with self.lock:
            t = self.now()
            boards = []
            for bid in sorted(self.boards):
                b = self.boards[bid]
                if b.changed_seq <= since_seq:
                    continue
                boards.append(
                    {
                        "id": bid,
                        "last_heard": round(b.last_heard, 3),
                        "first_heard": round(b.first_heard, 3),
                        "messages": b.messages,
                        "heartbeat": b.heartbeat,
                        "heartbeat_at": b.heartbeat_at,
                        "nodes": [b.nodes[i].as_dict(since_seq) for i in sorted(b.nodes)],
                    }
                )
            dumps = {f"{k[0]}/{k[1]}": d["dump_id"] for k, d in self.latest_dump.items()}
            return {
                "t": round(t, 3),
                "wall": time.time(),
                "seq": self.seq,
                "bus": self.bus_stats(),
                "boards": boards,
                "board_ids": sorted(self.boards),
                "dumps": dumps,
                "newest_frame_wall": self.last_frame_wall,
            }

    def latest_tree(self, board: int, node: int) -> dict | None:
        with self.lock:
            return self.latest_dump.get((board, node))

    def frames_since(self, t_from: float) -> tuple[list[can.Message], bool]:
        """Frames heard at or after `t_from` (server seconds), and whether the
        ring had already dropped some of that span."""
        kept, truncated = self.frame_copy_since(t_from)
        return kept.messages(), truncated

    def frame_copy_since(self, t_from: float) -> tuple[FrameRing, bool]:
        """frames_since as a compact copy (29 bytes a frame) for the download,
        taken under the lock and written out after it."""
        with self.lock:
            kept = self.history.copy_since(t_from)
            oldest = self.history.oldest_t()
            truncated = self.history.dropped > 0 and oldest is not None and oldest > t_from
        return kept, truncated


# ------------------------------------------------------------------ layout
def load_layout(path: Path) -> dict[int, tuple[float, float]]:
    """Board positions: a JSON object `{"<board id>": [x, y]}` (or {"x":, "y":}),
    or a simulator scenario or installation file, JSON or TOML (its
    boards[].id and boards[].position; docs/installation.md)."""
    try:
        if Path(path).suffix.lower() == ".toml":
            from cbla.commission import read_table

            data = read_table(Path(path))
        else:
            data = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileError as e:
        raise LayoutFileError(str(e)) from None
    except FileNotFoundError:
        raise LayoutFileError(f"{path}: no such layout file") from None
    except (OSError, ValueError) as e:
        raise LayoutFileError(f"{path}: malformed layout file: {e}") from None
    items: list[tuple[Any, Any]]  # checked one by one below
    if isinstance(data, dict) and isinstance(data.get("boards"), list):
        items = [(b.get("id"), b.get("position", [0, 0])) for b in data["boards"] if isinstance(b, dict)]
    elif isinstance(data, dict):
        items = list(data.items())
    else:
        raise LayoutFileError(f"{path}: a layout is a JSON object board id -> [x, y], or a scenario file")
    out: dict[int, tuple[float, float]] = {}
    for key, pos in items:
        try:
            bid = int(key)
            if isinstance(pos, dict):
                pos = [pos["x"], pos["y"]]
            x, y = (float(pos[0]), float(pos[1]))
            if len(pos) != 2 or not (math.isfinite(x) and math.isfinite(y)):
                raise ValueError
        except (TypeError, ValueError, KeyError, IndexError):
            raise LayoutFileError(f"{path}: board {key!r}: position must be two finite numbers, got {pos!r}") from None
        if not ids.MIN_NODE_ID <= bid <= ids.MAX_NODE_ID:
            raise LayoutFileError(f"{path}: board id must be {ids.MIN_NODE_ID}..{ids.MAX_NODE_ID}, got {key!r}")
        out[bid] = (x, y)
    return out
