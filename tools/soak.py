"""Fault-injected soak (issue 12): the sanitizer build of cbla-sim runs the
soak4 scenario in real time (four boards on a bus that drops 1 % of frames,
corrupts 0.1 % and destroys 0.2 % with error frames; board 2 power-cycled,
board 3 cut in the middle of a configuration write) behind its socketcand
endpoint, with hostile clients beside a well-behaved `cbla log`.

It fails (exit 1, the reason on stderr) unless: the simulator ends cleanly
with no sanitizer report; the configuration set before each power cut is in
force after it; every board's IR shares and heartbeats continue to the end;
injected faults and refused client frames are counted where a user sees
them (summary.json, heartbeats, `cbla decode`); the recording decodes
completely. Prints `soak_<name>=<value> <unit>` figures.

    .venv/bin/python tools/soak.py --sim build/asan/cbla-sim [--out DIR]
"""

from __future__ import annotations

import argparse
import http.client
import json
import os
import random
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "host" / "tests"))
from test_cli_support import free_port, wait_port  # noqa: E402  (the CLI tests' helpers)

SCENARIO = "soak4"
DURATION_S = 60.0
POWER_CYCLE_S = 20.0  # board 2, back on 1.5 s later (scenarios/soak4.json)
MID_WRITE_ARMED_S = 25.0  # board 3 loses power inside its next configuration write
RIDGE_BEFORE = {2: 0.031, 3: 0.032}
RIDGE_CUT = 0.045  # the write board 3 does not survive
WEB_PHASE_S = 31.0  # R3 R4: the web view's load (a few seconds)
LOCK_PHASE_S, LOCK_PATIENCE_S = 35.0, 16.0  # R2: eight silent clients from 35 s; a new client gets in within 16 s
FLOOD_BURST = 3000  # frames per flood burst (more than one client's inbox share)
FLOOD_SOURCE = 125  # no board has this id
SANITIZER_MARKS = ("AddressSanitizer", "LeakSanitizer", "runtime error:", "UndefinedBehaviorSanitizer")


class SoakFailure(Exception):
    pass


def check(cond: bool, what: str) -> None:
    if not cond:
        raise SoakFailure(what)


def cbla_command(port: int, *args: str) -> tuple[list[str], dict[str, str]]:
    """`cbla ARGS` on the simulator's socketcand endpoint, and its environment."""
    env = dict(os.environ, COLUMNS="200")
    env.pop("CBLA_INTERFACE", None)
    bus = ["-i", "socketcand", "-c", "can0", "--bus-kwargs", "host=127.0.0.1", f"port={port}"]
    return [sys.executable, "-m", "cbla.cli", *bus, *args], env


def cbla(port: int, *args: str, timeout: float = 30.0) -> subprocess.CompletedProcess:
    cmd, env = cbla_command(port, *args)
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)


# ------------------------------------------------------------------ hostile clients
class Hostile:
    """Threads that misbehave against the endpoint for the whole run and
    reconnect whenever the server closes them."""

    def __init__(self, port: int):
        self.port = port
        self.stop = threading.Event()
        self.lock = threading.Lock()
        self.n = {"connections": 0, "closed_by_server": 0, "flood_frames_sent": 0, "garbage_bytes_sent": 0}
        self.threads = [
            threading.Thread(target=f, daemon=True)
            for f in (self.silent, self.silent, self.half_handshake, self.garbage, self.non_reader, self.flooder)
        ]

    def count(self, key: str, k: int = 1) -> None:
        with self.lock:
            self.n[key] += k

    def start(self) -> None:
        for t in self.threads:
            t.start()

    def join(self) -> None:
        self.stop.set()
        for t in self.threads:
            t.join(timeout=5)

    def connect(self, rcvbuf: int = 0) -> socket.socket | None:
        s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        if rcvbuf:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
        s.settimeout(2.0)
        try:
            s.connect(("127.0.0.1", self.port))
        except OSError:
            s.close()
            return None
        self.count("connections")
        return s

    def until_closed(self, s: socket.socket, every: float = 0.2, send: bytes | None = None, read: bool = True) -> None:
        """Waits until the server closes `s` (or the soak ends)."""
        s.settimeout(every)
        while not self.stop.is_set():
            try:
                if send is not None:
                    s.sendall(send)
                if read:
                    if s.recv(65536) == b"":
                        self.count("closed_by_server")
                        return
                else:
                    time.sleep(every)
            except TimeoutError:
                continue
            except OSError:
                self.count("closed_by_server")
                return

    def drain(self, s: socket.socket, seconds: float) -> bool:
        """Reads what the server sends for `seconds`; False once it has closed `s`."""
        s.settimeout(0.05)
        end = time.monotonic() + seconds
        while time.monotonic() < end and not self.stop.is_set():
            try:
                if s.recv(65536) == b"":
                    self.count("closed_by_server")
                    return False
            except TimeoutError:
                pass
            except OSError:
                self.count("closed_by_server")
                return False
        return True

    def loop(self, session, rcvbuf: int = 0) -> None:
        while not self.stop.is_set():
            s = self.connect(rcvbuf)
            if s is None:
                time.sleep(0.5)
                continue
            try:
                session(s)
            finally:
                s.close()
            time.sleep(0.2)

    def silent(self) -> None:  # connects, never says a word
        self.loop(lambda s: self.until_closed(s))

    def half_handshake(self) -> None:  # opens the channel, never enters raw mode
        def session(s):
            s.sendall(b"< open can0 >")
            self.until_closed(s)

        self.loop(session)

    def garbage(self) -> None:  # junk, broken and unknown messages
        rng = random.Random(7)

        def session(s):
            while not self.stop.is_set():
                junk = bytes(rng.randrange(256) for _ in range(2048)) + b"< send zz 9 >< frobnicate >< open"
                try:
                    s.sendall(junk)
                except OSError:
                    self.count("closed_by_server")
                    return
                self.count("garbage_bytes_sent", len(junk))
                if not self.drain(s, 0.1):
                    return

        self.loop(session)

    def non_reader(self) -> None:  # raw mode, then never reads a byte
        def session(s):
            s.sendall(b"< open can0 >< rawmode >")
            self.until_closed(s, every=0.5, send=b"< echo >", read=False)

        self.loop(session, rcvbuf=4096)  # a small window fills within seconds

    def flooder(self) -> None:  # raw mode, bursts of sends far beyond what the bus carries
        # Well-formed single-frame StepTelemetry of a board 125 that does not
        # exist: boards filter the kind, so their error counters keep showing
        # the bus faults alone.
        import cbla.bus as cbus

        lines = []
        for tid in range(32):
            (f,) = cbus.message_frames(cbus.pb.StepTelemetry(step=tid + 1), source=FLOOD_SOURCE, transfer_id=tid)
            lines.append(f"< send {f.id:x} {len(f.data)} {' '.join(f'{b:x}' for b in f.data)} >".encode())
        burst = b"".join(lines[k % 32] for k in range(FLOOD_BURST))

        def session(s):
            s.sendall(b"< open can0 >< rawmode >")
            while not self.stop.is_set():
                try:
                    s.sendall(burst)
                except OSError:
                    self.count("closed_by_server")
                    return
                self.count("flood_frames_sent", FLOOD_BURST)
                if not self.drain(s, 2.0):  # reads, so it is not reaped
                    return

        self.loop(session)


# ------------------------------------------------------------------ the well-behaved host
class Host:
    def __init__(self, port: int):
        self.port = port
        self.waits: list[float] = []

    def request(self, *args: str, want_rc=(0,), patience: float = 15.0) -> subprocess.CompletedProcess:
        """Runs a cbla request, trying again while the endpoint turns it away
        (exit 4: no connection) or the faulty bus loses it (exit 5)."""
        t0 = time.monotonic()
        while True:
            p = cbla(self.port, *args)
            if p.returncode in want_rc:
                self.waits.append(time.monotonic() - t0)
                return p
            if p.returncode not in (4, 5) or time.monotonic() - t0 > patience:
                raise SoakFailure(f"cbla {' '.join(args)}: exit {p.returncode}: {p.stderr.strip()[-400:]}")
            time.sleep(0.3)

    def ridge(self, board: int) -> float:
        p = self.request("config", "get", str(board), "0", "ridge", "--json")
        return float(json.loads(p.stdout)["values"]["ridge"])


class Lockers:
    """Issue 22 R2: eight clients that take what they can of the endpoint's
    eight slots and then say nothing (four back in bcm mode, four in raw mode
    reading nothing) until release() (or `seconds`)."""

    def __init__(self, port: int, seconds: float):
        self.port = port
        self.end = time.monotonic() + seconds
        self.released = threading.Event()
        self.connections = 0
        self.closed = 0  # of the bcm-mode ones, seen closed by the server
        self.lock = threading.Lock()
        self.threads = [threading.Thread(target=self.hold, args=(k < 4,), daemon=True) for k in range(8)]

    def start(self) -> None:
        for t in self.threads:
            t.start()

    def release(self) -> None:
        self.released.set()

    def holding(self) -> bool:
        return not self.released.is_set() and time.monotonic() < self.end

    def join(self) -> None:
        for t in self.threads:
            t.join(timeout=10)

    def hold(self, bcm: bool) -> None:
        """Connects until it gets a slot (the table may be full), then holds
        it silently; once closed it does not come back (the issue's clients)."""
        while self.holding():
            s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
            try:
                s.settimeout(2.0)
                s.connect(("127.0.0.1", self.port))
                if not s.recv(64).startswith(b"< hi >"):  # turned away: try again
                    time.sleep(0.2)
                    continue
                with self.lock:
                    self.connections += 1
                s.sendall(b"< open can0 >< rawmode >" + (b"< bcmmode >" if bcm else b""))
                # A raw-mode one never reads: it holds its slot as long as it is let.
                while self.holding():
                    if bcm and _closed_after_draining(s):
                        with self.lock:
                            self.closed += 1
                        break
                    time.sleep(0.2)
                return
            except OSError:
                time.sleep(0.2)
            finally:
                s.close()


def _closed_after_draining(s: socket.socket) -> bool:
    """Reads whatever is waiting without blocking; whether the server closed `s`."""
    try:
        while True:
            if s.recv(65536, socket.MSG_DONTWAIT) == b"":
                return True
    except BlockingIOError:
        return False
    except OSError:
        return True


class WebLoad:
    """Issue 22 R3 R4: a real `cbla web --allow-config` on the endpoint, hit by
    8 concurrent log downloads, 120 concurrent anonymous tree requests and
    cross-origin requests, while the page's own requests are timed."""

    def __init__(self, port: int, out: Path):
        self.port = free_port()
        cmd, env = cbla_command(port, "web", "--allow-config", "--port", str(self.port))
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=open(out / "cbla-web.stderr", "w"), env=env)
        self.token = None
        assert self.proc.stdout is not None
        for _ in range(5):
            line = self.proc.stdout.readline().decode()
            if line.startswith("cbla web: access token "):
                self.token = line.split()[-1]
            if line.startswith("cbla web: open "):
                break
        wait_port(self.port, self.proc, timeout=30.0)

    def get(self, path: str, headers: dict | None = None, read_slowly: bool = False) -> tuple[int, int, float]:
        """(status, body bytes, seconds) of one request."""
        t0 = time.monotonic()
        c = http.client.HTTPConnection("127.0.0.1", self.port, timeout=60)
        c.request("GET", path, headers={"Host": f"127.0.0.1:{self.port}", **(headers or {})})
        r = c.getresponse()
        size = 0
        while chunk := r.read(64 * 1024):
            size += len(chunk)
            if read_slowly:
                time.sleep(0.02)
        c.close()
        return r.status, size, time.monotonic() - t0

    def run(self) -> dict:
        token = {"X-CBLA-Token": self.token or ""}
        with ThreadPoolExecutor(48) as pool:
            downloads = [pool.submit(self.get, "/api/log", None, True) for _ in range(8)]
            trees = [pool.submit(self.get, f"/api/tree/{1 + k % 126}/0") for k in range(120)]
            time.sleep(0.3)
            state_s = [self.get("/api/state")[2] for _ in range(5)]
            config = self.get("/api/config/1/0", token)
            cross = [
                self.get("/api/config/1/0", {**token, "Origin": "http://attacker.example"})[0],
                self.get("/api/tree/2/0", {"Sec-Fetch-Site": "cross-site", "Sec-Fetch-Mode": "no-cors"})[0],
                self.get("/api/log", {"Origin": "null"})[0],
            ]
            got_downloads = [f.result() for f in downloads]
            got_trees = [f.result() for f in trees]
        check(config[0] == 200, f"cbla web: a tokened configuration request during the flood: HTTP {config[0]}")
        check(cross == [403, 403, 403], f"cbla web: cross-origin requests answered {cross}")
        served = [d for d in got_downloads if d[0] == 200]
        check(served and all(d[1] > 0 for d in served), f"cbla web: downloads {got_downloads}")
        check(
            # 404: a board id not on the bus, refused at once once the heard boards are known
            all(d[0] in (200, 429) for d in got_downloads) and all(t[0] in (200, 404, 429, 504) for t in got_trees),
            f"cbla web: unexpected statuses {[d[0] for d in got_downloads]} {[t[0] for t in got_trees]}",
        )
        rss_kb = 0
        for line in Path(f"/proc/{self.proc.pid}/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                rss_kb = int(line.split()[1])
        return {
            "web_state_latency_max_s": max(state_s),
            "web_config_during_flood_s": config[2],
            "web_downloads_served": len(served),
            "web_downloads_refused": sum(d[0] == 429 for d in got_downloads),
            "web_tree_requests_answered": sum(t[0] != 429 for t in got_trees),
            "web_tree_requests_refused": sum(t[0] == 429 for t in got_trees),
            "web_cross_origin_refused": cross.count(403),
            "web_peak_rss_mb": round(rss_kb / 1024.0, 1),
        }

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


def sleep_until(t0: float, t: float) -> None:
    left = t0 + t - time.monotonic()
    if left > 0:
        time.sleep(left)


def soak(sim: Path, out: Path) -> dict:
    run = out / "run"
    port = free_port()
    env = dict(
        os.environ, ASAN_OPTIONS="detect_leaks=1:abort_on_error=0", UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1"
    )
    sim_err = open(out / "cbla-sim.stderr", "w")
    proc = subprocess.Popen(
        [str(sim), SCENARIO, "--out", str(run), "--realtime", "--quiet", "--socketcand", f"127.0.0.1:{port}"],
        stdout=subprocess.DEVNULL,
        stderr=sim_err,
        cwd=REPO,
        env=env,
    )
    t0 = time.monotonic()
    hostile = Hostile(port)
    log = None
    web: WebLoad | None = None
    figures: dict = {}
    try:
        try:
            wait_port(port, proc, timeout=30.0)
        except RuntimeError as e:
            raise SoakFailure(str(e)) from None
        rec = out / "rec.blf"
        log_cmd, env_log = cbla_command(
            port, "log", "-o", str(rec), "--no-status", "--duration", str(DURATION_S - 4.0 - (time.monotonic() - t0))
        )
        log = subprocess.Popen(log_cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env_log)
        web = WebLoad(port, out)
        time.sleep(1.0)
        hostile.start()
        host = Host(port)
        sleep_until(t0, 4.0)
        for board, ridge in RIDGE_BEFORE.items():
            host.request("config", "set", str(board), "0", f"ridge={ridge}")
        check(
            time.monotonic() - t0 < POWER_CYCLE_S - 1.0,
            "the machine is too slow: the configuration was not set before the first power cut",
        )
        # Board 2 goes off at 20 s and comes back at 21.5 s; board 3 is cut
        # inside the write this request causes, so it never answers.
        sleep_until(t0, MID_WRITE_ARMED_S + 1.0)
        host.request("config", "set", "3", "0", f"ridge={RIDGE_CUT}", "--retries", "0", "--timeout", "1", want_rc=(5,))
        sleep_until(t0, 30.0)
        after = {board: host.ridge(board) for board in RIDGE_BEFORE}
        for board, ridge in RIDGE_BEFORE.items():
            check(
                abs(after[board] - ridge) < 1e-6,
                f"board {board}: ridge {after[board]} after its power cut, {ridge} was set before it",
            )
        figures["client_wait_max_s"] = max(host.waits)
        # R3 R4: the web view under downloads, a tree flood and cross-origin requests.
        sleep_until(t0, WEB_PHASE_S)
        figures.update(web.run())
        # R2: eight silent clients try to lock the endpoint, and hold on until
        # a new client (`cbla boards`) got in: it must, by reaping or eviction
        # alone; `cbla log` and `cbla web` (listeners) keep recording.
        sleep_until(t0, LOCK_PHASE_S)
        lockers = Lockers(port, DURATION_S)
        lockers.start()
        time.sleep(4.0)  # they hold every slot they can get by now
        t_lock = time.monotonic()
        try:
            host.request("boards", "--wait", "1.5", patience=LOCK_PATIENCE_S)
        finally:
            lockers.release()
        figures["r2_new_client_wait_s"] = round(time.monotonic() - t_lock, 3)
        lockers.join()
        figures["r2_locker_connections"] = lockers.connections
        check(lockers.closed > 0, "no silent bcm-mode client was closed by the endpoint")
        rc = proc.wait(timeout=DURATION_S + 60)
        log_out, log_err = log.communicate(timeout=30)
    finally:
        hostile.join()
        if web is not None:
            web.stop()
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        if log is not None and log.poll() is None:
            log.kill()
        sim_err.close()
    err_text = (out / "cbla-sim.stderr").read_text()
    reports = sum(err_text.count(m) for m in SANITIZER_MARKS)
    check(reports == 0, f"sanitizer report(s) in cbla-sim's stderr:\n{err_text[-3000:]}")
    check(rc == 0, f"cbla-sim exit {rc}:\n{err_text[-2000:]}")
    check(log.returncode == 0, f"cbla log exit {log.returncode}: {log_err[-500:]}")

    summary = json.loads((run / "summary.json").read_text())
    # The recording decodes completely (exit 0: nothing truncated or
    # malformed) and gives what the live session decoded.
    dec = subprocess.run(
        [sys.executable, "-m", "cbla.cli", "decode", str(out / "rec.blf"), "-o", str(out / "decoded.jsonl")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    check(dec.returncode == 0, f"cbla decode exit {dec.returncode}: {dec.stderr[-500:]}")
    decoded = [json.loads(x) for x in (out / "decoded.jsonl").read_text().splitlines()]
    live = (out / "rec.blf.jsonl").read_text().splitlines()
    check(len(decoded) == len(live) > 0, f"decoded {len(decoded)} messages, the live session {len(live)}")
    m = re.search(r"decoded (\d+) messages from (\d+) frames, dropped (\d+)", dec.stderr)
    check(m is not None, f"unexpected decode summary: {dec.stderr}")
    log_frames, host_dropped = int(m.group(2)), int(m.group(3))

    # IR sharing and heartbeats from every board, to the end of the run.
    boards = sorted(int(b) for b in summary["boards"])
    last = {}
    for r in decoded:
        if r["kind"] in ("heartbeat", "ir_share"):
            key = (r["source"], r["kind"])
            last[key] = max(last.get(key, 0.0), r["timestamp"])
    end_t = DURATION_S - 4.0 - 3.0  # the log stops 4 s before the end; allow a 3 s gap
    for b in boards:
        for kind in ("heartbeat", "ir_share"):
            check(
                last.get((b, kind), 0.0) > end_t - 10.0,
                f"board {b}: last {kind} at {last.get((b, kind))} s of a {DURATION_S} s run",
            )
    hb = {}
    for r in decoded:
        if r["kind"] == "heartbeat":
            hb[r["source"]] = r["message"]
    check(int(hb[2].get("uptime_s", 0)) < int(hb[1].get("uptime_s", 0)), "board 2's uptime shows no restart")
    sb = summary["boards"]
    check(
        sb["2"]["power_cuts"] == 1 and sb["3"]["power_cuts_mid_config_write"] == 1,
        f"power cuts: {[(k, v['power_cuts'], v['power_cuts_mid_config_write']) for k, v in sb.items()]}",
    )

    # Injected faults happened and are counted; their effects show in the boards' heartbeats.
    bus = summary["bus"]
    check(bus["dropped"] > 0 and bus["corrupted"] > 0 and bus["error_frames"] > 0, f"no faults injected: {bus}")
    # Per board the most its heartbeats counted (a power cut restarts the counters).
    rx_errors: dict[int, int] = {}
    for r in decoded:
        if r["kind"] == "heartbeat":
            n = sum(int(r["message"].get(k, 0)) for k in ("rx_dropped", "crc_errors", "toggle_errors", "timeouts"))
            rx_errors[r["source"]] = max(rx_errors.get(r["source"], 0), n)
    board_counted = sum(rx_errors.values())
    check(board_counted > 0, "no board counted a receive error on a faulty bus")
    sc = summary["socketcand"]
    flood = hostile.n["flood_frames_sent"]
    check(sc["inbox_overflow"] > 0, "the flood never filled a client's inbox share")
    check(
        sc["frames_from_clients"] + sc["inbox_overflow"] >= flood,
        f"client frames unaccounted: {sc} vs {flood} flood frames sent",
    )
    check(
        sc["frames_to_bus"] + sc["frames_waiting_at_end"] == sc["frames_from_clients"]
        and sc["frames_refused_by_bus"] == 0,
        f"frames taken from clients but not put on the bus: {sc}",
    )
    check(
        sc["clients_reaped_handshake"] > 0
        and sc["clients_reaped_stalled"] > 0
        and sc["clients_dropped_garbage"] + sc["clients_dropped_overlong"] > 0
        and sc["bad_messages"] > 0,
        f"hostile clients not handled: {sc}",
    )
    check(
        sc["clients_reaped_idle"] + sc["clients_evicted"] > 0,
        f"silent clients that reached raw mode were never reaped or evicted: {sc}",
    )

    # IR shares: a board counts the neighbours' shares it missed (gaps in their
    # seq); the simulator counts, per sender, the shares the bus lost (dropped
    # or corrupted). A board never power-cut must have missed what the bus
    # lost of every other sender, less at most the corrupted shares it still
    # took (one frame, no CRC: a flipped value bit leaves its seq intact).
    lost_by = {int(k): int(v) for k, v in bus.get("ir_shares_lost_by_source", {}).items()}
    check(sum(lost_by.values()) > 0, f"the bus lost no IR share: {lost_by}")
    missed_uncut = expected_uncut = 0
    for b in boards:
        if sb[str(b)]["power_cuts"] or sb[str(b)]["power_cuts_mid_config_write"]:
            continue
        missed = int(sb[str(b)]["bus"]["ir_shares_missed"])
        expected = sum(v for s_, v in lost_by.items() if s_ != b)
        check(
            expected - bus["corrupted"] <= missed <= expected,
            f"board {b}: {missed} IR shares counted missed, the bus lost {expected} of the others'",
        )
        missed_uncut += missed
        expected_uncut += expected
    check(expected_uncut > 0, "no board ran the whole soak without a power cut")

    figures.update(
        {
            "ir_shares_missed": sum(int(v["bus"]["ir_shares_missed"]) for v in sb.values()),
            "ir_shares_missed_uncut_boards": missed_uncut,
            "ir_shares_lost_on_bus_for_uncut_boards": expected_uncut,
            "duration_s": summary["duration_s"],
            "boards": len(boards),
            "frames_on_bus": bus["frames"],
            "frames_dropped_counted": bus["dropped"],
            "frames_corrupted_counted": bus["corrupted"],
            "error_frames_counted": bus["error_frames"],
            "board_rx_errors_counted": board_counted,
            "host_rx_dropped_counted": host_dropped,
            "log_frames": log_frames,
            "log_messages_decoded": len(decoded),
            "client_frames_flooded": flood,
            "client_frames_to_bus": sc["frames_to_bus"],
            "client_frames_waiting_at_end": sc["frames_waiting_at_end"],
            "client_frames_refused_counted": sc["inbox_overflow"],
            "clients_accepted": sc["clients_accepted"],
            "clients_turned_away": sc["clients_rejected"],
            "clients_reaped_handshake": sc["clients_reaped_handshake"],
            "clients_reaped_stalled": sc["clients_reaped_stalled"],
            "clients_reaped_idle": sc["clients_reaped_idle"],
            "clients_evicted": sc["clients_evicted"],
            "clients_dropped_garbage": sc["clients_dropped_garbage"],
            "clients_dropped_overlong": sc["clients_dropped_overlong"],
            "bad_messages_counted": sc["bad_messages"],
            "client_frames_dropped_for_slow_readers": sc["frames_dropped_slow_clients"],
            "power_cuts": sum(v["power_cuts"] for v in sb.values()),
            "power_cuts_mid_config_write": sum(v["power_cuts_mid_config_write"] for v in sb.values()),
            "store_writes_board3": int(hb[3].get("store_writes", 0)),
            "sanitizer_reports": reports,
        }
    )
    return figures


UNITS = {
    "duration_s": "s",
    "client_wait_max_s": "s",
    "r2_new_client_wait_s": "s",
    "web_state_latency_max_s": "s",
    "web_config_during_flood_s": "s",
    "web_peak_rss_mb": "MB",
}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sim", type=Path, required=True, help="cbla-sim binary (the sanitizer build)")
    ap.add_argument("--out", type=Path, help="keep the run here (default: a temporary folder, removed on success)")
    a = ap.parse_args(argv)
    out = a.out or Path(tempfile.mkdtemp(prefix="cbla-soak-"))
    out.mkdir(parents=True, exist_ok=True)
    try:
        figures = soak(a.sim.resolve(), out)
    except (SoakFailure, subprocess.TimeoutExpired) as e:
        print(f"soak: FAIL: {e}\n(run kept in {out})", file=sys.stderr)
        return 1
    for k, v in figures.items():
        unit = UNITS.get(k, "frames" if "frames" in k else "count")
        print(f"soak_{k}={v:.3f} {unit}" if isinstance(v, float) else f"soak_{k}={v} {unit}")
    if a.out is None:
        shutil.rmtree(out, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
