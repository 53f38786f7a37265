"""Hostile and careless inputs (issue 12) against the real simulator binary
and the real python-can socketcand client: strict numbers in scenarios and
on the command line, client frames queued (or refused and counted) instead of
silently lost, silent connections reaped so a fresh client gets in."""

from __future__ import annotations

import json
import resource
import signal
import socket
import subprocess
import time
from pathlib import Path

import can  # python-can: a dependency of the host tool, never skipped
import pytest
from test_cli_support import REPO, bus_args, cli, sim_binary, simulator

import cbla.bus as cbus
from cbla.bus import ids
from cbla.cli import EXIT_OK
from cbla.params import BY_NAME

SIM = sim_binary()
pytestmark = pytest.mark.skipif(not SIM.exists(), reason=f"cbla-sim not built at {SIM} (set CBLA_BUILD_DIR)")


def run_sim(*args, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([str(SIM), *map(str, args)], capture_output=True, text=True, timeout=timeout, cwd=REPO)


def exp2_with(tmp_path: Path, raw_edit) -> Path:
    """exp2.json with a textual edit (to write numbers JSON libraries would normalise)."""
    text = (REPO / "scenarios" / "exp2.json").read_text()
    edited = raw_edit(text)
    assert edited != text, "the edit must change the scenario"
    p = tmp_path / "edited.json"
    p.write_text(edited)
    return p


def _set_field(text: str, key: str, value: str) -> str:
    d = json.loads(text)
    d[key] = "@@"
    return json.dumps(d).replace('"@@"', value)


@pytest.mark.parametrize(
    "key,value,message",
    [
        ("duration_s", "1e999", "number overflow"),  # used to abort (std::out_of_range, exit 134)
        ("seed", "1.5", "whole number"),  # used to run as seed 1
        ("seed", "-1", "seed"),
        ("telemetry_every", "2.5", "whole number"),
    ],
)
def test_scenario_numbers_are_strict(tmp_path, key, value, message):
    p = exp2_with(tmp_path, lambda t: _set_field(t, key, value))
    r = run_sim(p, "--out", tmp_path / "o", "--quiet", "--duration", "1")
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert message in r.stderr and "terminate" not in r.stderr, r.stderr


@pytest.mark.parametrize(
    "edit,message",
    [
        # nlohmann keeps the last of two equal keys: this ran for 1e6 s
        (lambda t: t.replace('"duration_s"', '"duration_s": 5, "duration_s"', 1), 'duplicate key "duration_s"'),
        (lambda t: t.replace('"bus"', '"bus": {"enabled": false}, "bus"', 1), 'duplicate key "bus"'),
        (lambda t: t.replace('"enabled"', '"enabled": false, "enabled"', 1), 'duplicate key "enabled" (in "bus")'),
    ],
    ids=["top-level number", "top-level object", "nested"],
)
def test_duplicate_keys_in_a_scenario_are_refused(tmp_path, edit, message):
    p = exp2_with(tmp_path, edit)
    r = run_sim(p, "--out", tmp_path / "o", "--quiet", "--duration", "1")
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert message in r.stderr, r.stderr
    assert not (tmp_path / "o").exists(), "refused before anything is written"


@pytest.mark.parametrize(
    "option,value",
    [
        ("--duration", "0x10"),
        ("--duration", "10s"),
        ("--duration", "inf"),
        ("--duration", "nan"),
        ("--seed", "1.5"),
        ("--seed", "0x10"),
        ("--seed", "99999999999"),
        ("--socketcand", "127.0.0.1:abc"),  # used to bind a random port and exit 0
        ("--socketcand", "127.0.0.1:29652x"),  # used to bind 29652
        ("--socketcand", "localhostx:29652"),  # used to exit 1
        ("--socketcand", "127.0.0.1:70000"),
        ("--socketcand", "127.0.0.1:"),
        ("--socketcand", ":29652"),
        ("--socketcand", "127.0.0.1:-1"),
    ],
)
def test_command_line_numbers_are_strict(tmp_path, option, value):
    r = run_sim("exp2", "--out", tmp_path / "o", "--quiet", "--duration", "1", option, value, timeout=20)
    assert r.returncode == 2, (option, value, r.returncode, r.stderr)
    assert option in r.stderr, r.stderr


def _file_size_limit(limit: int):
    """preexec_fn: writes past `limit` bytes fail with EFBIG (SIGXFSZ ignored),
    as a full disk fails them with ENOSPC."""

    def apply():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return apply


@pytest.mark.parametrize("name", ["steps.csv", "bus.log"])
def test_a_full_disk_is_an_error_not_a_short_file(tmp_path, name):
    """The rows still buffered at the end go out when the file is closed;
    a failure there (here: a file size limit, as ENOSPC) must not end the run with 0."""
    out = tmp_path / "o"
    fewer_steps = ["--steps-every", "1000000"] if name == "bus.log" else ["--no-bus-log"]
    r = subprocess.run(
        [str(SIM), "exp2", "--out", str(out), "--quiet", "--duration", "20", *fewer_steps],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=REPO,
        preexec_fn=_file_size_limit(20_000),
    )
    assert r.returncode == 1, (r.returncode, r.stderr)
    assert f"cannot write {out}/{name}" in r.stderr, r.stderr


PLANTED = ["summary.json", "steps.csv", "bus.log", "trees/1_protocell.json"]


def test_planted_symlinks_in_the_run_folder_are_replaced_never_followed(tmp_path):
    """Issue 22 R5: every file of the run folder is written in place of the
    name (unlinked and created exclusively, or written beside it and renamed),
    so a link planted there cannot make the simulator overwrite its target."""
    out = tmp_path / "o"
    (out / "trees").mkdir(parents=True)
    victims = {}
    for name in PLANTED:
        victim = tmp_path / f"victim-{name.replace('/', '_')}"
        victim.write_text("precious\n")
        (out / name).symlink_to(victim)
        victims[name] = victim
    r = run_sim("exp2", "--out", out, "--quiet", "--duration", "5", "--force", timeout=60)
    assert r.returncode == 0, r.stderr
    for name, victim in victims.items():
        assert victim.read_text() == "precious\n", f"{name}'s target was written"
        assert not (out / name).is_symlink() and (out / name).stat().st_size > 0, name
    assert json.loads((out / "summary.json").read_text())["steps"] > 0
    assert not [p for p in out.iterdir() if p.name.startswith(".cbla-sim-")], "no temporary file left"


def test_a_config_store_that_is_a_symlink_is_refused(tmp_path):
    out = tmp_path / "o"
    (out / "config").mkdir(parents=True)
    victim = tmp_path / "victim.bin"
    victim.write_bytes(b"precious" * 100)
    (out / "config" / "board1.bin").symlink_to(victim)
    r = run_sim("exp2", "--out", out, "--quiet", "--duration", "2", "--force", timeout=60)
    assert r.returncode == 1, (r.returncode, r.stderr)
    assert "board1.bin is a symbolic link: refused" in r.stderr, r.stderr
    assert victim.read_bytes() == b"precious" * 100


def test_a_previous_run_is_never_replaced_silently(tmp_path):
    out = tmp_path / "o"
    r = run_sim("exp1", "--out", out, "--quiet", "--duration", "2", timeout=60)
    assert r.returncode == 0, r.stderr
    before = (out / "summary.json").read_bytes()
    r = run_sim("exp1", "--out", out, "--quiet", "--duration", "3", timeout=60)
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert "is not empty" in r.stderr and "--force" in r.stderr, r.stderr
    assert (out / "summary.json").read_bytes() == before
    r = run_sim("exp1", "--out", out, "--quiet", "--duration", "3", "--force", timeout=60)
    assert r.returncode == 0, r.stderr
    assert json.loads((out / "summary.json").read_text())["duration_s"] == pytest.approx(3.0)


# ------------------------------------------------------------------ live endpoint
def socketcand_bus(port: int) -> can.BusABC:
    return can.Bus(interface="socketcand", host="127.0.0.1", port=port, channel="can0")


def summary_after(out: Path, ctx) -> dict:
    ctx.__exit__(None, None, None)
    return json.loads((out / "summary.json").read_text())


def test_a_56_frame_transfer_and_back_to_back_config_sets_get_through(tmp_path):
    out = tmp_path / "run"
    ctx = simulator(out, "exp2", duration=60)
    port, _proc = ctx.__enter__()
    try:
        time.sleep(0.5)
        sender, listener = socketcand_bus(port), socketcand_bus(port)
        time.sleep(0.5)  # both past the rawmode quiet period
        # The longest transfer the protocol allows, sent back to back. A kind
        # boards do not consume, so only the other client and bus.log see it.
        can_id = ids.make_id(ids.Kind.STEP_TELEMETRY, 125, 0, None)
        frames = cbus.split_transfer(can_id, 7, bytes(range(256)) + bytes(cbus.MAX_TRANSFER_PAYLOAD - 256))
        assert len(frames) == cbus.MAX_TRANSFER_FRAMES == 56
        for f in frames:
            sender.send(f.to_can())
        got: list[bytes] = []
        deadline = time.monotonic() + 5
        while len(got) < len(frames) and time.monotonic() < deadline:
            m = listener.recv(timeout=0.2)
            if m is not None and m.arbitration_id == can_id:
                got.append(bytes(m.data))
        assert got == [f.data for f in frames], f"{len(got)} of {len(frames)} frames arrived"
        sender.shutdown()
        listener.shutdown()
        # Two 20-value ConfigSets back to back (to two nodes): both answered.
        board = json.loads((REPO / "scenarios" / "exp2.json").read_text())["boards"][0]["id"]
        values = {}
        for node in (0, 1):
            p = cli(*bus_args(port), "config", "get", board, node, "--json", check_rc=EXIT_OK)
            values[node] = json.loads(p.stdout)["values"]
        bus = socketcand_bus(port)
        time.sleep(0.3)
        for node in (0, 1):
            msg = cbus.pb.ConfigSet(
                node=node, values=[cbus.pb.ParamValue(id=BY_NAME[k], value=v) for k, v in values[node].items()]
            )
            assert len(msg.values) == 21  # every ParamId
            for f in cbus.message_frames(msg, source=126, destination=board, transfer_id=node):
                bus.send(f.to_can())
        dec = cbus.Reassembler(local_node_id=126)
        replies: set[int] = set()
        deadline = time.monotonic() + 5
        while len(replies) < 2 and time.monotonic() < deadline:
            m = bus.recv(timeout=0.2)
            if m is None or not m.is_extended_id:
                continue
            t = dec.push(cbus.Frame.from_can(m), int(m.timestamp * 1000) & 0xFFFFFFFF)
            if t is not None and t.id.kind == ids.Kind.CONFIG_REPLY:
                r = cbus.decode_transfer(t, dec.counters)
                if isinstance(r, cbus.pb.ConfigReply) and r.accepted:
                    replies.add(r.node)
        bus.shutdown()
        assert replies == {0, 1}
    finally:
        s = summary_after(out, ctx)
    sc = s["socketcand"]
    assert sc["inbox_overflow"] == 0 and sc["frames_refused_by_bus"] == 0, sc
    assert sc["frames_to_bus"] == sc["frames_from_clients"] >= 56 + 2 * 20, sc


def test_frames_beyond_the_inbox_are_refused_and_counted(tmp_path):
    out = tmp_path / "run"
    ctx = simulator(out, "exp2", duration=60)
    port, _proc = ctx.__enter__()
    sent = 6000  # more than one client's share of the inbox, far more than the bus takes in the time
    try:
        s = socket.create_connection(("127.0.0.1", port))
        s.recv(64)
        s.sendall(b"< open can0 >< rawmode >")
        time.sleep(0.3)
        line = b"< send 1fffff00 8 0 1 2 3 4 5 6 7 >"
        s.sendall(line * sent)
        time.sleep(1.5)
        s.close()
    finally:
        summary = summary_after(out, ctx)
    sc = summary["socketcand"]
    assert sc["inbox_overflow"] > 0, sc
    assert sc["frames_from_clients"] + sc["inbox_overflow"] == sent, sc
    assert sc["frames_to_bus"] + sc["frames_waiting_at_end"] == sc["frames_from_clients"], (
        "what the inbox took reached the bus, or was still waiting when the run ended"
    )


def test_silent_connections_do_not_lock_clients_out(tmp_path):
    out = tmp_path / "run"
    ctx = simulator(out, "exp2", duration=60)
    port, _proc = ctx.__enter__()
    silent: list[socket.socket] = []
    try:
        # Silent connections until the server's client table (8) is full: the
        # next connection is turned away.
        full = False
        while not full and len(silent) < 16:
            c = socket.create_connection(("127.0.0.1", port), timeout=2.0)
            greeting = c.recv(64)
            full = b"too many clients" in greeting
            if full:
                c.close()
            else:
                silent.append(c)
        assert full and len(silent) == 8, len(silent)
        t0 = time.monotonic()
        ok = None
        while time.monotonic() - t0 < 10:
            p = cli(*bus_args(port), "boards", "--wait", "1.5", "--json", timeout=30)
            if p.returncode == EXIT_OK:
                ok = time.monotonic() - t0
                break
            time.sleep(0.5)
        assert ok is not None, "no client got in while 8 silent connections stayed open"
        assert ok < 8.0
    finally:
        for s in silent:
            s.close()
        summary = summary_after(out, ctx)
    # Every silent connection was let go by the server: reaped at its
    # handshake timeout, or (on a loaded machine, when a new client came
    # first) evicted to make room.
    sc = summary["socketcand"]
    assert sc["clients_reaped_handshake"] + sc["clients_evicted"] >= 8, json.dumps(sc)


# ------------------------------------------------------------------ host tool
def test_decode_fails_on_an_empty_jsonl_and_a_cut_blf(tmp_path):
    from cbla.cli import EXIT_FILE

    empty = tmp_path / "empty.jsonl"
    empty.write_text("")
    p = cli("decode", empty)
    assert p.returncode == EXIT_FILE and "no records" in p.stderr, p.stderr
    blf = tmp_path / "s.blf"
    with can.Logger(str(blf)) as w:
        for k in range(3000):
            for f in cbus.message_frames(cbus.pb.Heartbeat(uptime_s=k, config_version=5), 3, 0, k % 32):
                w.on_message_received(
                    can.Message(timestamp=1000.0 + k * 0.01, arbitration_id=f.id, is_extended_id=True, data=f.data)
                )
    assert cli("decode", blf).returncode == EXIT_OK
    data = blf.read_bytes()
    cut = tmp_path / "cut.blf"
    cut.write_bytes(data[: len(data) * 2 // 3])
    p = cli("decode", cut)
    assert p.returncode == EXIT_FILE and "truncated" in p.stderr, (p.returncode, p.stderr)
    assert p.stdout.count("heartbeat") > 0, "what could be read is still written"


@pytest.mark.parametrize(
    "extra",
    [["--retries", "1000000"], ["--retries", "11"], ["--retries", "-1"], ["--timeout", "0.001"], ["--timeout", "1e9"]],
)
def test_request_retries_and_timeouts_are_bounded(extra):
    from test_cli_support import free_port

    from cbla.cli import EXIT_USAGE

    port = free_port()  # nothing listens: the arguments are refused before the bus
    for cmd in (["config", "get", "1", "0"], ["tree", "1", "0"]):
        p = cli("--bus-kwargs", f"port={port}", *cmd, *extra, timeout=10)
        assert p.returncode == EXIT_USAGE, (cmd, extra, p.returncode, p.stderr)


def test_host_id_must_not_be_a_board_id(tmp_path):
    from test_cli_support import free_port

    from cbla.cli import EXIT_USAGE

    p = cli("--host-id", "5", "--bus-kwargs", f"port={free_port()}", "config", "get", "5", "0", timeout=10)
    assert p.returncode == EXIT_USAGE and "--host-id 5" in p.stderr, p.stderr
    # A board elsewhere on the bus already uses the host id: say so, do not blame the board asked.
    board = json.loads((REPO / "scenarios" / "exp2.json").read_text())["boards"][0]["id"]
    with simulator(tmp_path / "run", "exp2", duration=30) as (port, _proc):
        time.sleep(1.2)
        p = cli(
            "--host-id",
            str(board),
            *bus_args(port),
            "config",
            "get",
            "99",
            "0",
            "--retries",
            "0",
            "--timeout",
            "1.5",
            timeout=20,
        )
    assert p.returncode == EXIT_USAGE and f"host id {board}" in p.stderr, (p.returncode, p.stderr)


@pytest.mark.parametrize(
    "args,code",
    [
        (["config", "get", "0x10", "0"], 2),  # used to be board 16
        (["config", "get", "1_0", "0"], 2),
        (["config", "set", "1", "0", "kga_window=1.5"], 2),  # an integer parameter
        (["config", "set", "1", "0", "ridge=inf"], 2),
        (["config", "set", "1", "0", "ridge=0x1p-3"], 2),
        (["config", "set", "1", "0", "telemetry_decimation=0x10"], 2),
        (["-b", "1e6", "boards"], 2),
        (["boards", "--wait", "inf"], 2),
        (["--host-id", "0x7e", "boards"], 2),
    ],
)
def test_cli_numbers_are_strict(args, code):
    from test_cli_support import free_port

    p = cli("--bus-kwargs", f"port={free_port()}", *args, timeout=10)  # nothing listens: refused before the bus
    assert p.returncode == code, (args, p.returncode, p.stderr)


def test_a_fractional_port_is_not_rounded():
    from test_cli_support import free_port

    from cbla.cli import EXIT_INTERFACE

    p = cli("--bus-kwargs", f"port={free_port()}.5", "boards", "--wait", "0.2", timeout=10)
    assert p.returncode == EXIT_INTERFACE and "port" in p.stderr, (p.returncode, p.stderr)


def _row(n: int) -> dict:
    return {
        "name": f"row{n}",
        "duration_s": 1,
        "seed": 1,
        "idle": True,
        "boards": [{"id": i + 1, "position": [1.2 * i, 0], "nodes": ["protocell"]} for i in range(n)],
        "bus": {"enabled": True},
    }


def test_a_row_of_78_boards_runs_and_127_are_refused(tmp_path):
    # 78 boards: the largest bus the web view and the bus benchmarks are sized
    # for; board ids are 1..126, so 127 boards cannot be told apart.
    ok = tmp_path / "row78.json"
    ok.write_text(json.dumps(_row(78)))
    r = run_sim(str(ok), "--out", str(tmp_path / "o78"), "--quiet", "--no-bus-log")
    assert r.returncode == 0, r.stderr
    assert len(json.loads((tmp_path / "o78" / "summary.json").read_text())["boards"]) == 78
    bad = tmp_path / "row127.json"
    rows = _row(127)
    rows["boards"][-1]["id"] = 126  # ids must stay in range; the count alone is refused first
    bad.write_text(json.dumps(rows))
    r = run_sim(str(bad), "--out", str(tmp_path / "o127"), "--quiet")
    assert r.returncode == 2 and "at most 126 boards" in r.stderr, r.stderr
