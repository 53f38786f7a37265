"""CLI behaviour that needs no running bus: help, argument and file errors,
decoding a recording written by python-can's own writers."""

import json

import can
import pytest
from test_cli_support import cli, free_port

import cbla.bus as cb
from cbla.bus import pb
from cbla.cli import EXIT_FILE, EXIT_INTERFACE, EXIT_NO_BUS, EXIT_OK, EXIT_UNKNOWN, EXIT_USAGE, main
from cbla.records import mode_name

COMMANDS = [
    [],
    ["log"],
    ["decode"],
    ["boards"],
    ["config"],
    ["config", "get"],
    ["config", "set"],
    ["tree"],
    ["plot"],
    ["sim"],
]


@pytest.mark.parametrize("cmd", COMMANDS, ids=lambda c: " ".join(c) or "top")
def test_help_explains_every_option(cmd, capsys):
    assert main([*cmd, "--help"]) == 0
    out = capsys.readouterr().out
    assert "usage: cbla" in out
    # every option listed in the usage line has its own help text
    for line in out.splitlines():
        s = line.strip()
        if s.startswith("--") and "  " not in s and "," not in s:
            idx = out.splitlines().index(line)
            assert out.splitlines()[idx + 1].strip(), f"option without help: {s}"


def test_top_help_lists_exit_codes(capsys):
    main(["--help"])
    out = capsys.readouterr().out
    for code in (3, 4, 5, 6, 7, 8, 9):
        assert f"  {code}  " in out


def test_usage_errors():
    assert main([]) == EXIT_USAGE
    assert main(["log"]) == EXIT_USAGE  # -o missing
    assert main(["log", "-o", "x.blf", "--rotate-size", "1", "--rotate-time", "2"]) == EXIT_USAGE
    assert main(["--bus-kwargs", "novalue", "boards"]) == EXIT_USAGE
    assert main(["log", "-o", "x.unknown", "--duration", "1"]) == EXIT_USAGE  # checked before the bus
    assert main(["--host-id", "0", "boards"]) == EXIT_USAGE


def test_unknown_interface():
    p = cli("-i", "no_such_adapter", "boards", "--wait", "0.2")
    assert p.returncode == EXIT_INTERFACE
    assert "unknown interface 'no_such_adapter'" in p.stderr
    assert main(["--bus-kwargs", "port=notaport", "boards"]) == EXIT_INTERFACE


def test_connection_refused_is_fast_and_clear():
    port = free_port()  # nothing listens there
    p = cli("--bus-kwargs", "host=127.0.0.1", f"port={port}", "boards", "--wait", "0.5", timeout=8)
    assert p.returncode == EXIT_NO_BUS
    assert f"127.0.0.1:{port}" in p.stderr and "Traceback" not in p.stderr


def test_unknown_parameter_and_node_are_refused_before_the_bus():
    # No server on this port: the names are checked before connecting.
    port = free_port()
    p = cli("--bus-kwargs", f"port={port}", "config", "get", "1", "0", "no_such_param")
    assert p.returncode == EXIT_UNKNOWN and "unknown parameter 'no_such_param'" in p.stderr
    p = cli("--bus-kwargs", f"port={port}", "config", "set", "1", "0", "warp=9")
    assert p.returncode == EXIT_UNKNOWN
    p = cli("--bus-kwargs", f"port={port}", "config", "get", "1", "7")
    assert p.returncode == EXIT_UNKNOWN and "node must be 0..3" in p.stderr
    p = cli("--bus-kwargs", f"port={port}", "tree", "200", "0")
    assert p.returncode == EXIT_UNKNOWN and "board id" in p.stderr


def test_malformed_files(tmp_path):
    bad = tmp_path / "bad.asc"
    bad.write_text("this is not\nan ASC file at all <<<\n")
    assert cli("decode", tmp_path / "missing.blf").returncode == EXIT_FILE
    p = cli("decode", bad)
    assert p.returncode == EXIT_FILE and "Traceback" not in p.stderr
    blf = tmp_path / "bad.blf"
    blf.write_bytes(b"LOGG" + b"\xff" * 200)
    p = cli("decode", blf)
    assert p.returncode == EXIT_FILE and "Traceback" not in p.stderr
    assert cli("decode", tmp_path / "x.unknownsuffix").returncode == EXIT_FILE
    js = tmp_path / "bad.jsonl"
    js.write_text('{"kind": "heartbeat", "message": {}}\nnot json\n')
    assert cli("tree", "1", "0", "--from", js).returncode == EXIT_FILE
    params = tmp_path / "p.toml"
    params.write_text("split_threshold = = 3\n")
    p = cli("--bus-kwargs", f"port={free_port()}", "config", "set", "1", "0", "--file", params)
    assert p.returncode == EXIT_FILE and "malformed" in p.stderr
    cfg = tmp_path / "cbla.toml"
    cfg.write_text("interface = [\n")
    import os
    import subprocess
    import sys

    r = subprocess.run(
        [sys.executable, "-m", "cbla.cli", "boards"],
        capture_output=True,
        text=True,
        env=dict(os.environ, CBLA_CONFIG=str(cfg)),
    )
    assert r.returncode == EXIT_FILE


def _write_session(path, messages):
    """Frames of (source, destination, msg) written by python-can's writer."""
    tids: dict[tuple, int] = {}
    t = 1000.0
    with can.Logger(str(path)) as w:
        for src, dst, m in messages:
            k = cb.kind_of(m)
            tid = tids.get((src, k), 0)
            tids[(src, k)] = (tid + 1) % 32
            for f in cb.message_frames(m, src, dst, tid):
                t += 0.001
                w.on_message_received(can.Message(timestamp=t, arbitration_id=f.id, is_extended_id=True, data=f.data))
        # garbage the decoder must count and skip
        w.on_message_received(can.Message(timestamp=t + 1, arbitration_id=0x123, is_extended_id=False, data=b"\x01"))


@pytest.mark.parametrize("suffix", [".blf", ".asc", ".log", ".csv", ".db"])
def test_decode_recordings_of_every_format(tmp_path, suffix):
    sent = [
        (3, 0, pb.Heartbeat(uptime_s=12, engine_mode=[2, 1], config_version=5)),
        (
            3,
            0,
            pb.StepTelemetry(
                node=1, step=77, t_ms=3850, s=[0.25, 0.5, 1.5], m=[0.75], error=0.125, region=2, region_count=3
            ),
        ),
        (
            3,
            126,
            pb.ConfigReply(
                node=1,
                accepted=True,
                config_version=5,
                values=[pb.ParamValue(id=i, value=float(i)) for i in range(1, 21)],
            ),
        ),
    ]
    rec = tmp_path / f"s{suffix}"
    _write_session(rec, sent)
    out = tmp_path / "out.jsonl"
    assert main(["decode", str(rec), "-o", str(out)]) == EXIT_OK
    got = [json.loads(line) for line in out.read_text().splitlines()]
    assert [g["kind"] for g in got] == ["heartbeat", "step_telemetry", "config_reply"]
    assert [mode_name(m) for m in got[0]["message"]["engine_mode"]] == ["active", "idle"]
    assert got[1]["message"]["s"] == [0.25, 0.5, 1.5] and got[1]["message"]["step"] == 77
    assert len(got[2]["message"]["values"]) == 20 and got[2]["destination"] == 126
    csv_out = tmp_path / "out.csv"
    assert main(["decode", str(rec), "--kind", "step_telemetry", "-o", str(csv_out)]) == EXIT_OK
    lines = csv_out.read_text().splitlines()
    assert len(lines) == 2 and "s_2" in lines[0] and ",77," in lines[1]


def test_plot_a_recording(tmp_path):
    pytest.importorskip("cbla.figures")
    sent = [
        (
            1,
            0,
            pb.StepTelemetry(
                node=n,
                step=k,
                t_ms=50 * k,
                s=[0.1 * k, 0.2],
                m=[0.01 * k],
                error=0.5 / (k + 1),
                mean_error=0.4 / (k + 1),
                action_value=0.01 * k,
                region=k % 3,
                region_count=3,
                idle=k > 30,
            ),
        )
        for k in range(60)
        for n in (0, 1)
    ]
    rec = tmp_path / "tele.blf"
    _write_session(rec, sent)
    out = tmp_path / "fig"
    assert main(["plot", str(rec), "--out", str(out)]) == EXIT_OK
    assert any(p.suffix == ".png" and p.stat().st_size > 1000 for p in out.iterdir())
    # a recording does not know when people came in: --entry marks it
    assert main(["plot", str(rec), "--out", str(tmp_path / "fig_entry"), "--entry", "1.5", "--entry", "2"]) == EXIT_OK
    assert (tmp_path / "fig_entry" / "fig13.png").stat().st_size > 1000
    for bad in ("-1", "nan", "inf", "soon"):
        assert main(["plot", str(rec), "--out", str(out), "--entry", bad]) == EXIT_USAGE
    # a recording without telemetry is refused clearly
    hb = tmp_path / "hb.asc"
    _write_session(hb, [(1, 0, pb.Heartbeat(uptime_s=1))])
    assert main(["plot", str(hb), "--out", str(out)]) == EXIT_FILE
