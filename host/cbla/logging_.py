"""`cbla log` (record every frame + decoded JSON Lines) and `cbla decode`
(recorded file -> JSON Lines / CSV)."""

from __future__ import annotations

import contextlib
import csv
import json
import math
import os
import signal
import sqlite3
import sys
import time
from pathlib import Path
from typing import Any

import can
from can.io.logger import SizedRotatingLogger
from rich.console import Console
from rich.live import Live
from rich.text import Text

from cbla.errors import BusLost, CblaError, OutputFileError, RecordingError, TruncatedRecording, UsageError
from cbla.outputs import (
    check_distinct,
    check_writable_name,
    make_parent,
    open_output,
    open_sqlite,
    replaced_atomically,
)
from cbla.records import Decoder, mode_name
from cbla.transport import bus_alive, open_bus

# Formats python-can writes *and* reads back (`cbla decode`, `plot`, `tree --from`):
# not .txt (can.Printer's text has no reader).
LOG_SUFFIXES = (".blf", ".asc", ".log", ".csv", ".db", ".trc", ".mf4")


# One clock for a recording (docs/host.md, "Time"): `cbla log` stamps every
# frame with the host's wall clock when it arrives (whatever the adapter's own
# timestamps are: simulated time over socketcand, time since open on slcan),
# so every format keeps a real date; everything that reads a recording back
# (decode, plot, tree --from, the .jsonl) counts seconds since its first frame.
CLOCK_NOTE = "time: s since the recording's first frame (host clock)"


def jsonl_path_for(path: Path) -> Path:
    return path.with_name(path.name + ".jsonl")


def json_default(o):
    if isinstance(o, float) and not math.isfinite(o):
        return str(o)
    raise TypeError(type(o))


def dump_record(rec: dict) -> str:
    return json.dumps(rec, separators=(",", ":"), default=json_default)


# python-can writers that take an open file (opened here, see cbla.outputs),
# and whether in binary mode; .db is SqliteLogWriter's (below), .mf4 opens the name.
TEXT_WRITERS = (".asc", ".log", ".csv", ".trc", ".txt")
BINARY_WRITERS = (".blf",)
# `cbla log` flushes every file this often, so that a `kill -9` loses at
# most about this much (docs/host.md, "What a kill -9 keeps").
FLUSH_INTERVAL_S = 0.5


class SqliteLogWriter(can.io.generic.SizedMessageWriter):
    """A .db recording in python-can's own schema (the table `messages`:
    ts, arbitration_id, extended, remote, error, dlc, data; can.SqliteReader
    and `cbla decode` read it), on a connection cbla.outputs.open_sqlite
    opened: never through a link planted at the name, not even one put
    there while the file is being opened (python-can's SqliteWriter opens
    the name in its own thread, where nothing can check what it opened).
    An existing database gets its frames appended, as python-can's does.

    Frames are buffered and committed every FLUSH_INTERVAL_S (flush(), also
    once that long has passed when a frame comes), 500 frames, and at
    stop(); one transaction a commit, in the caller's thread."""

    MAX_BUFFERED = 500
    TABLE = "messages"

    def __init__(self, file, **kwargs: Any) -> None:
        self.path = Path(file)
        conn, self._fd = open_sqlite(self.path)
        self._conn: sqlite3.Connection | None = conn
        self._buffer: list[tuple] = []
        self._last_commit = time.monotonic()
        try:
            with self._conn:
                self._conn.execute(
                    f"CREATE TABLE IF NOT EXISTS {self.TABLE} (ts REAL, arbitration_id INTEGER, extended INTEGER, "
                    "remote INTEGER, error INTEGER, dlc INTEGER, data BLOB)"
                )
        except sqlite3.Error as e:  # an existing file that is not a database
            self._close()
            raise OutputFileError(f"cannot create {self.path}: {e}") from None

    def on_message_received(self, msg: can.Message) -> None:
        self._buffer.append(
            (
                msg.timestamp,
                msg.arbitration_id,
                msg.is_extended_id,
                msg.is_remote_frame,
                msg.is_error_frame,
                msg.dlc,
                bytes(msg.data),
            )
        )
        if len(self._buffer) >= self.MAX_BUFFERED or time.monotonic() - self._last_commit >= FLUSH_INTERVAL_S:
            self.flush()

    def flush(self) -> None:
        """The buffered frames committed now; OutputFileError when they cannot be."""
        self._last_commit = time.monotonic()
        if not self._buffer or self._conn is None:
            return
        try:
            with self._conn:
                self._conn.executemany(f"INSERT INTO {self.TABLE} VALUES (?, ?, ?, ?, ?, ?, ?)", self._buffer)
        except sqlite3.Error as e:  # a full disk, a removed folder
            raise OutputFileError(f"cannot write {self.path}: {e}") from None
        self._buffer.clear()

    def file_size(self) -> int:
        return os.fstat(self._fd).st_size if self._fd >= 0 else 0

    def _close(self) -> None:
        # The connection first: closing the other descriptor drops SQLite's locks (cbla.outputs.open_sqlite).
        if self._conn is not None:
            self._conn.close()
            self._conn = None
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1

    def stop(self) -> None:
        try:
            self.flush()
        finally:
            self._close()


def open_writer(path, **kwargs) -> can.io.generic.MessageWriter:
    """python-can's writer for the suffix of `path`, on a file opened without
    following a planted link (cbla.outputs.open_output)."""
    path = Path(path)
    suffix = path.suffix.lower()
    writers: dict[str, Any] = can.io.logger.MESSAGE_WRITERS  # each takes a path or an open file
    if suffix in TEXT_WRITERS or suffix in BINARY_WRITERS:
        f = open_output(path, binary=suffix in BINARY_WRITERS)
        try:
            return writers[suffix](file=f, **kwargs)
        except BaseException:
            f.close()
            raise
    if suffix == ".db":
        return SqliteLogWriter(path, **kwargs)
    make_parent(path)
    check_writable_name(path)
    return can.Logger(str(path), **kwargs)


class SafeSizedRotatingLogger(SizedRotatingLogger):
    """SizedRotatingLogger whose files are opened as open_writer opens them."""

    def _get_new_writer(self, filename):  # python-can types it as its sized writer: what open_writer returns
        return open_writer(filename, **self.writer_kwargs)


class TimedRotatingLogger(SafeSizedRotatingLogger):
    """SizedRotatingLogger that rolls over after a fixed time instead of size
    (python-can ships only the size-based one)."""

    def __init__(self, base_filename, max_seconds: float, **kwargs):
        super().__init__(base_filename, max_bytes=0, **kwargs)
        self.max_seconds = float(max_seconds)
        self._opened = time.monotonic()

    def should_rollover(self, msg: can.Message) -> bool:
        return time.monotonic() - self._opened >= self.max_seconds

    def do_rollover(self) -> None:
        super().do_rollover()
        self._opened = time.monotonic()


def check_log_suffix(path: Path) -> None:
    if path.suffix.lower() not in LOG_SUFFIXES:
        unreadable = " (python-can cannot read it back)" if path.suffix.lower() == ".txt" else ""
        raise UsageError(f"unsupported log suffix '{path.suffix}'{unreadable}: use one of {', '.join(LOG_SUFFIXES)}")


def make_writer(path: Path, rotate_size_mb: float | None, rotate_time_s: float | None):
    check_log_suffix(path)
    try:
        if rotate_size_mb:
            return SafeSizedRotatingLogger(str(path), max_bytes=int(rotate_size_mb * 1024 * 1024))
        if rotate_time_s:
            return TimedRotatingLogger(str(path), max_seconds=rotate_time_s)
        return open_writer(path)
    except CblaError:
        raise
    except (OSError, ValueError, ImportError) as e:
        raise OutputFileError(f"cannot create {path}: {e}") from None


def flush_writer(writer) -> None:
    """What python-can holds in memory goes to the file now, so that a
    killed `cbla log` keeps it. A BLF file keeps frames in a compressed
    container written when it is full; it is written here, and the header
    (object count, size) brought up to date, so the file reads whole up to
    this point. .db commits what it holds; .mf4 cannot: python-can's MF4
    writer writes the file only at stop()."""
    if isinstance(writer, can.io.logger.BaseRotatingLogger):
        writer = writer.writer
    if isinstance(writer, can.BLFWriter) and hasattr(writer, "_flush") and hasattr(writer, "_write_header"):
        blf = writer.file
        if blf is None or blf.closed:
            return
        while writer._buffer_size > 0:
            before = writer._buffer_size
            writer._flush()
            if writer._buffer_size >= before:
                break
        end = blf.tell()
        blf.seek(0)
        writer._write_header(end)
        blf.seek(end)
    if isinstance(writer, SqliteLogWriter):
        writer.flush()
        return
    f = getattr(writer, "file", None)
    if f is not None and not f.closed:
        f.flush()


class Stats:
    def __init__(self):
        self.start = time.monotonic()
        self.frames = 0
        self.window = []  # recent frame arrival times for the rate
        self.boards: dict[int, dict] = {}  # source -> last heartbeat message dict
        self.telemetry = 0
        self.messages = 0

    def frame(self, now: float):
        self.frames += 1
        self.window.append(now)
        while self.window and now - self.window[0] > 1.0:
            self.window.pop(0)

    def render(self, decoder: Decoder) -> Text:
        idle = active = 0
        for hb in self.boards.values():
            for mode in hb.get("engine_mode", []):
                idle += mode_name(mode) == "idle"
                active += mode_name(mode) == "active"
        board_errs = sum(
            int(hb.get(k, 0))
            for hb in self.boards.values()
            for k in ("rx_dropped", "crc_errors", "toggle_errors", "timeouts", "tx_overflow")
        )
        el = time.monotonic() - self.start
        return Text(
            f"{el:6.1f}s  frames {self.frames}  {len(self.window):5d} fr/s  boards {len(self.boards)} "
            f"{sorted(self.boards)}  engines active {active} idle {idle}  telemetry {self.telemetry}  "
            f"host drops {decoder.rx.counters.dropped}  board errors {board_errs}"
        )


def run_log(
    opts,
    out: Path,
    duration: float | None,
    rotate_size: float | None,
    rotate_time: float | None,
    jsonl: Path | None,
    status: bool | None,
) -> None:
    """Records until Ctrl-C, SIGTERM or `duration`; BusLost (after the files
    are closed and the summary printed) when the bus goes away."""
    if rotate_size and rotate_time:
        raise UsageError("use --rotate-size or --rotate-time, not both")
    if duration is not None and duration <= 0:
        raise UsageError("--duration must be > 0")
    check_log_suffix(out)
    jpath = jsonl or jsonl_path_for(out)
    check_distinct([], [("-o", out), ("--jsonl", jpath)])
    err = Console(stderr=True)
    bus = open_bus(opts)
    stop: dict[str, str | None] = {"why": None}

    def on_signal(signum, _frame):
        stop["why"] = signal.Signals(signum).name

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    writer = None
    jf = None
    bus_lost = False
    decoder = Decoder()
    stats = Stats()
    first_frame_at: float | None = None
    try:
        writer = make_writer(out, rotate_size, rotate_time)
        jf = open_output(jpath)
        if status is None:
            status = err.is_terminal
        live = Live(stats.render(decoder), console=err, refresh_per_second=4, transient=False) if status else None
        if live:
            live.start()
        end = None if duration is None else time.monotonic() + duration
        last_flush = last_check = time.monotonic()
        try:
            while stop["why"] is None:
                now = time.monotonic()
                if end is not None and now >= end:
                    break
                try:
                    msg = bus.recv(timeout=0.1)
                except can.CanError as e:
                    stop["why"] = f"bus lost: {e}"
                    bus_lost = True
                    break
                now = time.monotonic()
                if msg is None:
                    if now - last_check > 0.3:
                        last_check = now
                        if not bus_alive(bus):
                            stop["why"] = "bus lost: server closed the connection"
                            bus_lost = True
                            break
                else:
                    msg.timestamp = time.time()  # the recording's clock (CLOCK_NOTE)
                    if first_frame_at is None:
                        first_frame_at = msg.timestamp
                    writer(msg)
                    stats.frame(now)
                    out_rec = decoder.push(msg)
                    if out_rec is not None:
                        _, rec = out_rec
                        rec["timestamp"] = round(rec["timestamp"] - first_frame_at, 6)
                        if rec["kind"] == "heartbeat":
                            stats.boards[rec["source"]] = rec["message"]
                        elif rec["kind"] == "step_telemetry":
                            stats.telemetry += 1
                        jf.write(dump_record(rec) + "\n")
                        stats.messages += 1
                if now - last_flush > FLUSH_INTERVAL_S:
                    last_flush = now
                    try:
                        jf.flush()
                        flush_writer(writer)
                    except OSError as e:
                        raise OutputFileError(f"cannot write {out} or {jpath}: {e.strerror or e}") from None
                    if live:
                        live.update(stats.render(decoder))
        finally:
            if live:
                live.update(stats.render(decoder))
                live.stop()
    finally:
        # Whatever ended the session, close the files so nothing is lost.
        for s, h in old.items():
            signal.signal(s, h)
        try:
            if writer is not None:
                writer.stop()
            if jf is not None:
                jf.close()
        except OSError as e:  # a full disk shows here at the latest
            raise OutputFileError(f"cannot write {out} or {jpath}: {e.strerror or e}") from None
        finally:
            bus.shutdown()
    c = decoder.rx.counters
    err.print(
        f"recorded {stats.frames} frames, {stats.messages} messages from boards {sorted(stats.boards)} "
        f"to {out} and {jpath}; dropped {c.dropped} ({stop['why'] or 'duration reached'}); "
        f"{out.name} holds host wall-clock times, {jpath.name} and every reader {CLOCK_NOTE}"
    )
    if bus_lost:
        raise BusLost(f"{stop['why']} (output flushed and closed)")


# ------------------------------------------------------------------ reading back
def iter_frames(path: Path):
    """Frames of a python-can recording; RecordingError when unreadable."""
    if not path.exists():
        raise RecordingError(f"{path}: no such file")
    try:
        reader = can.LogReader(str(path))
    except ValueError as e:
        raise RecordingError(f"{path}: {e}") from None
    except Exception as e:  # the readers raise many types on garbage
        raise RecordingError(f"{path}: cannot read recording: {e}") from None
    n = 0
    first: float | None = None
    try:
        with reader:
            for msg in reader:
                n += 1
                # Every format, its own time base (a date in .blf and .asc, epoch seconds in .log
                # and .csv, the adapter's clock elsewhere): rebased to the first frame (CLOCK_NOTE).
                if first is None:
                    first = float(msg.timestamp)
                msg.timestamp = round(float(msg.timestamp) - first, 6)
                yield msg
    except CblaError:
        raise
    except Exception as e:
        raise RecordingError(f"{path}: malformed recording: {type(e).__name__}: {e}") from None
    check_complete(path, reader, n)


def check_complete(path: Path, reader, frames: int) -> None:
    """A BLF file's header counts its objects and bytes (written when the
    logger closes it): fewer on disk means the file was cut."""
    expected = int(getattr(reader, "object_count", 0) or 0)
    size = int(getattr(reader, "file_size", 0) or 0)
    actual = path.stat().st_size
    if (expected and frames < expected) or (size and actual < size):
        raise TruncatedRecording(
            f"{path}: truncated recording: {frames} of {expected} frames, "
            f"{actual} of {size} bytes (the file was cut; what was readable has been written)"
        )


def iter_records(path: Path, counters_out: dict | None = None):
    """Decoded records of a recording: a python-can log or a cbla .jsonl."""
    if path.suffix.lower() == ".jsonl":
        if not path.exists():
            raise RecordingError(f"{path}: no such file")
        try:
            f = open(path, "rb")
        except OSError as e:
            raise RecordingError(f"{path}: cannot read: {e.strerror or e}") from None
        with f:
            for n, raw in enumerate(f, 1):
                try:
                    line = raw.decode("utf-8")
                except UnicodeDecodeError as e:
                    raise RecordingError(f"{path}:{n}: not UTF-8 text ({e.reason} at byte {e.start})") from None
                if not line.strip():
                    continue
                try:
                    rec = json.loads(line)
                    if not isinstance(rec, dict) or "kind" not in rec or "message" not in rec:
                        raise ValueError("not a cbla record (an object with kind and message)")
                    if not isinstance(rec["message"], dict) or not isinstance(rec["kind"], str):
                        raise ValueError("not a cbla record (kind must be a name, message an object)")
                except ValueError as e:
                    raise RecordingError(f"{path}:{n}: malformed JSON line: {e}") from None
                yield rec
        return
    dec = Decoder()
    for msg in iter_frames(path):
        out = dec.push(msg)
        if out is not None:
            yield out[1]
    if counters_out is not None:
        counters_out.update(dec.rx.counters.as_dict())


def flatten(rec: dict) -> dict:
    row = {k: v for k, v in rec.items() if k != "message"}
    for k, v in rec["message"].items():
        if isinstance(v, list):
            for i, x in enumerate(v):
                row[f"{k}_{i}"] = x
        elif isinstance(v, dict):
            row[k] = json.dumps(v)
        else:
            row[k] = v
    return row


def _write_decoded(records, fmt: str, sink) -> int:
    """Writes the records as JSON Lines or CSV; the number written."""
    if fmt == "jsonl":
        n = 0
        for rec in records:
            sink.write(dump_record(rec) + "\n")
            n += 1
        return n
    rows = [flatten(r) for r in records]
    cols: list[str] = []
    seen = set()
    for r in rows:
        for k in r:
            if k not in seen:
                seen.add(k)
                cols.append(k)
    w = csv.DictWriter(sink, fieldnames=cols, extrasaction="ignore")
    w.writeheader()
    w.writerows(rows)
    return len(rows)


def run_decode(path: Path, fmt: str | None, out: Path | None, kinds: list[str] | None) -> None:
    if fmt is None:
        fmt = "csv" if out is not None and out.suffix.lower() == ".csv" else "jsonl"
    counters: dict = {}
    want = {k.lower() for k in kinds} if kinds else None
    records = (r for r in iter_records(path, counters) if want is None or r["kind"] in want)
    if out is not None:
        check_distinct([("recording", path)], [("-o", out)])
    with replaced_atomically(out) if out is not None else contextlib.nullcontext(sys.stdout) as sink:
        n = _write_decoded(records, fmt, sink)
    if path.suffix.lower() != ".jsonl" and not counters.get("frames"):
        raise RecordingError(f"{path}: no CAN frames in this file (empty, truncated or not a recording)")
    if path.suffix.lower() == ".jsonl" and n == 0 and not kinds:
        raise RecordingError(f"{path}: no records in this file (empty or not a cbla recording)")
    dropped = sum(v for k, v in counters.items() if k not in ("frames", "transfers", "ignored", "discarded"))
    Console(stderr=True).print(
        f"decoded {n} messages from {counters.get('frames', '?')} frames"
        f"{'' if not counters else f', dropped {dropped}'}; {CLOCK_NOTE}"
    )
