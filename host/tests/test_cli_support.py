"""Helpers for the CLI tests (no tests here): locating and starting the
simulator / socketcand test server, running the real CLI as a subprocess."""

from __future__ import annotations

import glob
import os
import signal
import socket
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

from cbla.errors import SimulatorNotFound
from cbla.simulator import BUILD_DIR_ENV, SIM_NAME, find_simulator

REPO = Path(__file__).resolve().parents[2]
# The tests run the simulator of this checkout's build unless told otherwise;
# set here so the CLI under test (a subprocess) looks in the same place.
BUILD_DIR = Path(os.environ.setdefault(BUILD_DIR_ENV, str(REPO / "build" / "native")))


def sim_binary() -> Path:
    """The cbla-sim the CLI runs; a path that does not exist when it is not built."""
    try:
        return find_simulator()
    except SimulatorNotFound:
        return BUILD_DIR / SIM_NAME


def find_testserver() -> Path | None:
    own = BUILD_DIR / "firmware" / "sim" / "tools" / "socketcand_testserver"
    if own.exists():
        return own
    # Before the native tree is built, any colleague's build of the same source.
    found = sorted(glob.glob(str(REPO / "build" / "*" / "firmware" / "sim" / "tools" / "socketcand_testserver")))
    return Path(found[0]) if found else None


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def bus_args(port: int, host: str = "127.0.0.1") -> list[str]:
    """The bus options of `cbla` and python-can's own tools for a socketcand endpoint."""
    return ["-i", "socketcand", "-c", "can0", "--bus-kwargs", f"host={host}", f"port={port}"]


def cli(*args, timeout: float = 60, check_rc: int | None = None) -> subprocess.CompletedProcess:
    env = dict(os.environ, COLUMNS="200")
    env.pop("CBLA_INTERFACE", None)
    p = subprocess.run(
        [sys.executable, "-m", "cbla.cli", *map(str, args)], capture_output=True, text=True, timeout=timeout, env=env
    )
    if check_rc is not None:
        assert p.returncode == check_rc, f"rc {p.returncode}\nstdout:\n{p.stdout}\nstderr:\n{p.stderr}"
    return p


def cli_bg(*args) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "cbla.cli", *map(str, args)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def wait_port(port: int, proc: subprocess.Popen, timeout: float = 20.0) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if proc.poll() is not None:
            raise RuntimeError(f"server exited early ({proc.returncode}): {proc.stderr.read() if proc.stderr else ''}")
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.5):
                return
        except OSError:
            time.sleep(0.1)
    raise RuntimeError(f"nothing listening on port {port} after {timeout} s")


def stop(proc: subprocess.Popen, sig=signal.SIGINT, timeout: float = 20.0) -> int:
    if proc.poll() is None:
        proc.send_signal(sig)
        try:
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.returncode


@contextmanager
def run_testserver(rate: int = 200, seconds: float = 0):
    exe = find_testserver()
    port = free_port()
    proc = subprocess.Popen(
        [str(exe), "--port", str(port), "--rate", str(rate), "--seconds", str(seconds)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        wait_port(port, proc)
        yield port, proc
    finally:
        stop(proc)


def run_simulator(scenario: str, out: Path, duration: float) -> None:
    """A whole run of the simulator in virtual time, without a bus endpoint."""
    cmd = [str(sim_binary()), scenario, "--out", str(out), "--duration", str(duration), "--quiet"]
    subprocess.run(cmd, cwd=REPO, check=True, timeout=120, capture_output=True)


@contextmanager
def simulator(out: Path, scenario: str = "exp2", duration: float | None = 600):
    """The simulator in real time behind a socketcand endpoint; yields (port, process).
    duration None: the scenario's own."""
    port = free_port()
    length = [] if duration is None else ["--duration", str(duration)]
    proc = subprocess.Popen(
        [
            str(sim_binary()),
            scenario,
            "--out",
            str(out),
            "--realtime",
            "--quiet",
            *length,
            "--socketcand",
            f"127.0.0.1:{port}",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=REPO,
    )
    try:
        wait_port(port, proc)
        yield port, proc
    finally:
        stop(proc)
