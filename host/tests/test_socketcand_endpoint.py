"""End-to-end: python-can's real socketcand client against the simulator's
socketcand server (the native `socketcand_testserver`, a SimBus paced in real
time with one talker).

Talker pattern, frame k at k/rate seconds of virtual time:
    id = 0x100 + (k % 8), data = k as 4 bytes big-endian + bitwise NOT of them.

The server binary is looked up under $CBLA_BUILD_DIR (test_cli_support:
default <repo>/build/native), in
firmware/sim/tools/; $CBLA_SOCKETCAND_TESTSERVER may name it directly. The
tests skip only if it is not built.
"""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import time
from itertools import pairwise
from pathlib import Path

import can  # python-can: a dependency of the host tool, never skipped
import pytest
from test_cli_support import BUILD_DIR, bus_args

RATE_HZ = 100
EXE_NAME = "socketcand_testserver"


def _find_server() -> Path | None:
    explicit = os.environ.get("CBLA_SOCKETCAND_TESTSERVER")
    if explicit:
        return Path(explicit) if Path(explicit).is_file() else None
    for rel in ("firmware/sim/tools", "bin", "."):
        p = BUILD_DIR / rel / EXE_NAME
        if p.is_file() and os.access(p, os.X_OK):
            return p
    return None


SERVER = _find_server()
pytestmark = pytest.mark.skipif(
    SERVER is None,
    reason=f"{EXE_NAME} is not built under {BUILD_DIR}: run "
    f"`cmake --build build/native --target {EXE_NAME}` (or set CBLA_BUILD_DIR / CBLA_SOCKETCAND_TESTSERVER)",
)


class ServerProcess:
    def __init__(self, *extra: str):
        self.proc = subprocess.Popen(
            [str(SERVER), "--port", "0", "--rate", str(RATE_HZ), "--seconds", "120", *extra],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        assert self.proc.stdout is not None and self.proc.stderr is not None  # both PIPE
        line = self.proc.stdout.readline()
        m = re.fullmatch(r"listening on (127\.0\.0\.1):(\d+)\n", line)
        if not m:
            self.proc.kill()
            raise RuntimeError(f"unexpected server banner {line!r}: {self.proc.stderr.read()}")
        self.host, self.port = m.group(1), int(m.group(2))
        self.stats: str | None = None

    def bus(self, **kw) -> can.BusABC:
        return can.Bus(interface="socketcand", host=self.host, port=self.port, channel="can0", **kw)

    def stop(self) -> str:
        """Stops the server (SIGINT) and returns its statistics line (stderr)."""
        if self.stats is None:
            if self.proc.poll() is None:
                self.proc.send_signal(signal.SIGINT)
            try:
                _, err = self.proc.communicate(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                _, err = self.proc.communicate()
            self.stats = err
        return self.stats

    def stat(self, name: str) -> int:
        m = re.search(rf"\b{name}=(\d+)", self.stop())
        assert m, self.stats
        return int(m.group(1))


@pytest.fixture
def server():
    s = ServerProcess()
    yield s
    err = s.stop()
    assert s.proc.returncode == 0, err


def talker_counter(msg: can.Message) -> int | None:
    """Counter k of a talker frame, or None if the frame is not one."""
    if not (0x100 <= msg.arbitration_id <= 0x107) or msg.dlc != 8:
        return None
    d = bytes(msg.data)
    k = int.from_bytes(d[:4], "big")
    if bytes(b ^ 0xFF for b in d[:4]) != d[4:] or msg.arbitration_id != 0x100 + k % 8:
        return None
    return k


def recv_talker(bus, n: int, timeout: float = 5.0) -> list[can.Message]:
    out: list[can.Message] = []
    end = time.monotonic() + timeout
    while len(out) < n and time.monotonic() < end:
        m = bus.recv(0.5)
        if m is not None and talker_counter(m) is not None:
            out.append(m)
    return out


def test_receives_talker_pattern_with_increasing_timestamps(server):
    with server.bus() as bus:
        msgs = recv_talker(bus, 30)
    assert len(msgs) == 30
    for m in msgs:
        assert m.is_extended_id and not m.is_error_frame
        assert talker_counter(m) is not None, m
    ks = [talker_counter(m) for m in msgs]
    # Loopback, a reading client: nothing lost, nothing reordered.
    assert ks == list(range(ks[0], ks[0] + len(ks)))
    ts = [m.timestamp for m in msgs]
    assert all(b > a for a, b in pairwise(ts))
    # Virtual delivery time: frame k is queued at k/RATE s and takes ~0.15 ms.
    for k, t in zip(ks, ts, strict=True):
        assert k / RATE_HZ < t < k / RATE_HZ + 0.002


def test_two_clients_both_receive(server):
    with server.bus() as a, server.bus() as b:
        ka = {talker_counter(m) for m in recv_talker(a, 20)}
        kb = {talker_counter(m) for m in recv_talker(b, 20)}
    assert len(ka) == 20 and len(kb) == 20
    assert ka & kb, "both clients see the same bus traffic"


def test_frame_from_one_client_reaches_the_other(server):
    with server.bus() as a, server.bus() as b:
        recv_talker(b, 1)  # b is streaming
        sent = can.Message(arbitration_id=0x1ABCDE0, data=[0xDE, 0xAD, 0xBE, 0xEF], is_extended_id=True)
        a.send(sent)
        empty = can.Message(arbitration_id=0x55, data=[], is_extended_id=True)
        a.send(empty)
        got = []
        end = time.monotonic() + 5
        while len(got) < 2 and time.monotonic() < end:
            m = b.recv(0.5)
            if m is not None and talker_counter(m) is None:
                got.append(m)
        # The sender does not get its own frames back (socketcand behaviour).
        end = time.monotonic() + 0.5
        own = []
        while time.monotonic() < end:
            m = a.recv(0.1)
            if m is not None and talker_counter(m) is None:
                own.append(m)
    assert [m.arbitration_id for m in got] == [0x1ABCDE0, 0x55]
    assert bytes(got[0].data) == b"\xde\xad\xbe\xef" and got[0].is_extended_id
    assert got[1].dlc == 0
    assert got[0].timestamp < got[1].timestamp
    assert own == []


def _raw_connect(server) -> socket.socket:
    s = socket.create_connection((server.host, server.port), timeout=5)
    assert s.recv(256) == b"< hi >"
    return s


def test_garbage_client_does_not_disturb_others(server):
    with server.bus() as good:
        recv_talker(good, 2)
        junk = _raw_connect(server)
        junk.sendall(bytes(range(256)).replace(b"<", b""))  # binary junk
        junk.sendall(b"< open can0 >")
        assert junk.recv(256) == b"< ok >"
        junk.sendall(b"< rawmode >")
        assert junk.recv(256) == b"< ok >"
        junk.sendall(b"< send 123 1 ff >< send zzzzzzzz 1 1 >< bogus >\x00\xff\r\n< send 00000100 9 >")
        junk.sendall(b"< send " + b"A" * 5000)  # endless message: this client gets dropped
        junk.settimeout(5)
        data = b""
        try:
            while chunk := junk.recv(65536):
                data += chunk
        except ConnectionResetError:
            pass
        junk.close()
        # The server closed the junk client (recv returned b""), and the good
        # client keeps receiving an unbroken sequence.
        msgs = recv_talker(good, 20)
    ks = [talker_counter(m) for m in msgs]
    assert len(ks) == 20 and ks == list(range(ks[0], ks[0] + 20))
    assert server.stat("dropped_overlong") == 1
    assert server.stat("bad_messages") >= 4
    assert server.stat("garbage_bytes") > 0
    assert server.stat("frames_from_clients") == 0


def test_abrupt_disconnects_are_fine(server):
    for _ in range(3):
        b = server.bus()
        recv_talker(b, 1)
        # Drop the TCP connection without a goodbye (RST via SO_LINGER 0).
        sock = socket.socket(fileno=os.dup(b._SocketCanDaemonBus__socket.fileno()))
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, b"\x01\x00\x00\x00\x00\x00\x00\x00")
        sock.close()
        b.shutdown()
    half = _raw_connect(server)
    half.sendall(b"< open ca")  # half a message, then gone
    half.close()
    with server.bus() as bus:
        assert len(recv_talker(bus, 10)) == 10


def test_can_logger_cli_records_a_readable_log(server, tmp_path):
    log = tmp_path / "bus.log"
    cmd = [
        sys.executable,
        "-m",
        "can.logger",
        *bus_args(server.port, host=server.host),
        "-f",
        str(log),
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(2.0)
    proc.send_signal(signal.SIGINT)  # the logger stops cleanly on Ctrl-C
    out, err = proc.communicate(timeout=15)
    assert proc.returncode == 0, err
    assert "Connected to SocketCanDaemonBus" in out
    msgs = list(can.LogReader(str(log)))
    ks = [talker_counter(m) for m in msgs]
    assert len(msgs) >= 50, (out, err)  # ~2 s at 100 Hz, minus start-up
    assert None not in ks
    assert ks == list(range(ks[0], ks[0] + len(ks)))
    ts = [m.timestamp for m in msgs]
    assert all(b > a for a, b in pairwise(ts))
