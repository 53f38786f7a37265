"""`cbla log` / `cbla decode` over a real socketcand endpoint (the project's
socketcand test server). Protocol traffic is put on its bus by a python-can
client encoding with cbla.bus; the server relays it to every other client."""

import json
import signal
import subprocess
import sys
import time

import can
import pytest
from test_cli_support import bus_args, cli, cli_bg, find_testserver, run_testserver, stop

import cbla.bus as cb
from cbla.bus import pb
from cbla.cli import EXIT_BUS_LOST, EXIT_OK, EXIT_TIMEOUT

pytestmark = pytest.mark.skipif(
    find_testserver() is None,
    reason="socketcand_testserver not built (cmake --build <build dir> --target socketcand_testserver)",
)


def inject(port: int, seconds: float, board: int = 9) -> int:
    """Sends heartbeats, telemetry and multi-frame replies for `seconds`; returns transfers sent."""
    bus = can.Bus(interface="socketcand", channel="can0", host="127.0.0.1", port=port)
    n = 0
    try:
        end = time.monotonic() + seconds
        k = 0
        while time.monotonic() < end:
            msgs = [pb.StepTelemetry(node=k % 4, step=k, t_ms=50 * k, s=[k * 0.5, 1.0], m=[0.25], error=1.0 / (k + 1))]
            if k % 10 == 0:
                msgs.append(pb.Heartbeat(uptime_s=k // 10, engine_mode=[2, 2, 1, 1]))
            for m in msgs:
                for f in cb.message_frames(m, board, 0, k % 32):
                    bus.send(f.to_can())
                n += 1
            k += 1
            time.sleep(0.02)
    finally:
        bus.shutdown()
    return n


def decoded(path):
    p = cli("decode", path, check_rc=EXIT_OK)
    return [json.loads(line) for line in p.stdout.splitlines()]


def key(r):
    return (r["kind"], r["source"], r["transfer_id"], json.dumps(r["message"], sort_keys=True))


def test_cbla_log_and_python_can_logger_record_the_same_session(tmp_path):
    with run_testserver(rate=50) as (port, _srv):
        ours = cli_bg(*bus_args(port), "log", "-o", tmp_path / "ours.blf", "--no-status")
        theirs = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "can.logger",
                *bus_args(port),
                "-f",
                str(tmp_path / "theirs.asc"),
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        time.sleep(2.5)  # both attached (python-can start-up + the server's raw-mode quiet period)
        sent = inject(port, 2.0)
        time.sleep(0.5)
        assert stop(ours) == EXIT_OK, ours.stderr and ours.stderr.read()
        stop(theirs)
    a = decoded(tmp_path / "ours.blf")
    b = decoded(tmp_path / "theirs.asc")
    assert len(a) == sent  # every injected transfer, none lost, none invented
    assert [key(r) for r in a] == [key(r) for r in b]
    # the JSON Lines written live by `cbla log` hold the same messages
    live = [json.loads(line) for line in (tmp_path / "ours.blf.jsonl").read_text().splitlines()]
    assert [key(r) for r in live] == [key(r) for r in a]
    kinds = {r["kind"] for r in a}
    assert kinds == {"step_telemetry", "heartbeat"}


def test_sigterm_flushes_and_closes_everything(tmp_path):
    with run_testserver(rate=500) as (port, _srv):
        p = cli_bg(*bus_args(port), "log", "-o", tmp_path / "s.log", "--no-status")
        time.sleep(2.0)
        inject(port, 0.5)
        assert stop(p, signal.SIGTERM) == EXIT_OK
    frames = list(can.LogReader(str(tmp_path / "s.log")))
    assert len(frames) > 300
    assert len((tmp_path / "s.log.jsonl").read_text().splitlines()) > 0


def test_lost_bus_ends_the_log_with_its_exit_code_and_readable_files(tmp_path):
    with run_testserver(rate=200, seconds=3) as (port, srv):
        t0 = time.monotonic()
        p = cli(*bus_args(port), "log", "-o", tmp_path / "lost.blf", "--no-status", timeout=30)
        took = time.monotonic() - t0
    assert p.returncode == EXIT_BUS_LOST, p.stderr
    assert took < 10
    assert "bus lost" in p.stderr
    assert len(list(can.LogReader(str(tmp_path / "lost.blf")))) > 100


def test_rotation_by_time_keeps_every_frame(tmp_path):
    with run_testserver(rate=400) as (port, _srv):
        cli(
            *bus_args(port),
            "log",
            "-o",
            tmp_path / "r.asc",
            "--rotate-time",
            "0.7",
            "--duration",
            "2.5",
            "--no-status",
            check_rc=EXIT_OK,
        )
    files = sorted(tmp_path.glob("r*.asc"))
    assert len(files) >= 3
    counts = [len(list(can.LogReader(str(f)))) for f in files]
    # ASC timestamps restart per file; the talker numbers its frames (first
    # 4 data bytes = k), so every k from first to last must be there once.
    ks = sorted(int.from_bytes(bytes(m.data[:4]), "big") for f in files for m in can.LogReader(str(f)))
    assert sum(counts) > 400 and all(c > 0 for c in counts)
    assert ks == list(range(ks[0], ks[0] + len(ks)))


def test_no_board_answers(tmp_path):
    with run_testserver(rate=10) as (port, _srv):
        p = cli(*bus_args(port), "boards", "--wait", "0.8")
        assert p.returncode == EXIT_TIMEOUT and "no board heard" in p.stderr
        p = cli(*bus_args(port), "config", "get", "5", "0", "--timeout", "0.3", "--retries", "1")
        assert p.returncode == EXIT_TIMEOUT and "did not answer" in p.stderr
        p = cli(*bus_args(port), "tree", "5", "0", "--timeout", "0.3", "--retries", "0")
        assert p.returncode == EXIT_TIMEOUT
