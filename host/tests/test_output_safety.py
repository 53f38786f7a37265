"""Issue 22, R1 R5 R7 R9: the host never destroys an input, never writes
through a planted link, refuses one file for two writers, and ends with a
clear error and exit 7 (no traceback) on impossible outputs and malformed
.jsonl input."""

from __future__ import annotations

import json
import os
import sqlite3
from dataclasses import dataclass

import can
import pytest

import cbla.bus as cb
from cbla.bus import pb
from cbla.cli import EXIT_FILE, EXIT_OK, EXIT_USAGE, main


@dataclass
class Ran:
    returncode: int
    stderr: str


@pytest.fixture
def cli(capfd):
    """The real CLI in this process (an exception escaping main() fails the
    test, as a traceback would): exit code and stderr."""

    def run(*args, check_rc: int | None = None) -> Ran:
        capfd.readouterr()
        rc = main([str(a) for a in args])
        r = Ran(rc, capfd.readouterr().err)
        if check_rc is not None:
            assert rc == check_rc, r
        return r

    return run


SUFFIXES = [".blf", ".asc", ".log", ".csv", ".db", ".jsonl"]


def write_recording(path, cli) -> None:
    """A heartbeat and a telemetry message, written by python-can's own writer
    (or, for .jsonl, decoded by `cbla decode` from such a recording)."""
    if path.suffix == ".jsonl":
        src = path.with_suffix(".log")
        write_recording(src, cli)
        cli("decode", src, "-o", path, check_rc=EXIT_OK)
        return
    t = 100.0
    with can.Logger(str(path)) as w:
        for tid, m in enumerate([pb.Heartbeat(uptime_s=3), pb.StepTelemetry(node=1, step=7, s=[0.5], m=[0.25])]):
            for f in cb.message_frames(m, 3, 0, tid):
                t += 0.001
                w.on_message_received(can.Message(timestamp=t, arbitration_id=f.id, is_extended_id=True, data=f.data))


def no_traceback(p) -> None:
    assert "Traceback" not in p.stderr, p.stderr


@pytest.mark.parametrize("suffix", SUFFIXES)
@pytest.mark.parametrize("how", ["same path", "symlink", "hard link"])
def test_decode_refuses_to_write_over_its_input(tmp_path, suffix, how, cli):
    rec = tmp_path / f"rec{suffix}"
    write_recording(rec, cli)
    before = rec.read_bytes()
    out = rec
    if how == "symlink":
        out = tmp_path / f"alias{suffix}"
        out.symlink_to(rec)
    elif how == "hard link":
        out = tmp_path / f"alias{suffix}"
        os.link(rec, out)
    p = cli("decode", rec, "-o", out)
    assert p.returncode == EXIT_USAGE, p.stderr
    no_traceback(p)
    assert "would destroy" in p.stderr, p.stderr
    assert rec.read_bytes() == before, "the recording is untouched"
    # and reading it through the link, writing to the real name
    if how != "same path":
        p = cli("decode", out, "-o", rec)
        assert p.returncode == EXIT_USAGE and rec.read_bytes() == before, p.stderr


def test_decode_output_replaces_a_planted_symlink_never_its_target(tmp_path, cli):
    rec = tmp_path / "rec.log"
    write_recording(rec, cli)
    victim = tmp_path / "victim.txt"
    victim.write_text("precious\n")
    out = tmp_path / "out.jsonl"
    out.symlink_to(victim)
    cli("decode", rec, "-o", out, check_rc=EXIT_OK)
    assert victim.read_text() == "precious\n"
    assert not out.is_symlink() and len(out.read_text().splitlines()) == 2


def test_a_decode_that_fails_before_writing_leaves_the_old_output(tmp_path, cli):
    out = tmp_path / "out.jsonl"
    out.write_text("previous\n")
    bad = tmp_path / "bad.jsonl"
    bad.write_text("not json\n")
    p = cli("decode", bad, "-o", out)
    assert p.returncode == EXIT_FILE and out.read_text() == "previous\n"
    assert not [f for f in tmp_path.iterdir() if f.name.endswith(".part")], "no temporary file left behind"


def virtual_log(cli, *args, duration: float = 0.3):
    return cli("-i", "virtual", "-c", "cbla-test-output-safety", "log", *map(str, args), "--duration", duration)


@pytest.mark.parametrize("how", ["same path", "symlink", "hard link"])
def test_log_refuses_one_file_for_two_writers(tmp_path, how, cli):
    log = tmp_path / "x.log"
    other = log
    if how == "symlink":
        other = tmp_path / "y.jsonl"
        other.symlink_to(log)
    elif how == "hard link":
        log.write_text("")
        other = tmp_path / "y.jsonl"
        os.link(log, other)
    p = virtual_log(cli, "-o", log, "--jsonl", other)
    assert p.returncode == EXIT_USAGE, p.stderr
    no_traceback(p)
    assert "same file" in p.stderr, p.stderr


@pytest.mark.parametrize("suffix", [".log", ".blf", ".asc", ".csv", ".db"])
def test_log_never_writes_through_a_planted_link(tmp_path, suffix, cli):
    victim = tmp_path / "victim.txt"
    victim.write_text("precious\n")
    out = tmp_path / f"rec{suffix}"
    out.symlink_to(victim)
    p = virtual_log(cli, "-o", out)
    assert p.returncode == EXIT_FILE, p.stderr
    no_traceback(p)
    assert "symbolic link" in p.stderr, p.stderr
    assert victim.read_text() == "precious\n"
    js = tmp_path / "planted.jsonl"
    js.symlink_to(victim)
    p = virtual_log(cli, "-o", tmp_path / f"fine{suffix}", "--jsonl", js)
    assert p.returncode == EXIT_FILE and victim.read_text() == "precious\n", p.stderr
    hard = tmp_path / f"hard{suffix}"
    os.link(victim, hard)
    p = virtual_log(cli, "-o", hard)
    assert p.returncode == EXIT_FILE and "hard links" in p.stderr and victim.read_text() == "precious\n", p.stderr


@pytest.mark.parametrize(
    "args",
    [
        ["-o", "/proc/cbla-no-such/y.log"],  # a folder that cannot be made
        ["-o", "/proc/cbla-no-such/y.db"],
        ["-o", "{tmp}/ok.log", "--jsonl", "/proc/self/cbla-no-such.jsonl"],  # an unwritable --jsonl
        ["-o", "{tmp}/ok.log", "--jsonl", "{tmp}"],  # a folder
    ],
)
def test_impossible_log_outputs_are_exit_7(tmp_path, args, cli):
    p = virtual_log(cli, *[a.format(tmp=tmp_path) for a in args])
    assert p.returncode == EXIT_FILE, (p.returncode, p.stderr)
    no_traceback(p)
    assert "cannot create" in p.stderr, p.stderr


@pytest.mark.parametrize(
    "content,message",
    [
        (b'{"kind": "heartbeat", "source": 1, "message": {"uptime_s": 1}}\n\xff\xfe\n', "not UTF-8"),
        (b'{"kind": "heartbeat", "source": 1, "message": 5}\n', "message an object"),
        (b'{"kind": "heartbeat", "source": 1, "message": [1, 2]}\n', "message an object"),
        (b'{"kind": 3, "source": 1, "message": {}}\n', "kind must be a name"),
    ],
)
@pytest.mark.parametrize("fmt", ["jsonl", "csv"])
def test_malformed_jsonl_is_exit_7(tmp_path, content, message, fmt, cli):
    bad = tmp_path / "bad.jsonl"
    bad.write_bytes(content)
    p = cli("decode", bad, "--format", fmt, "-o", tmp_path / f"out.{fmt}")
    assert p.returncode == EXIT_FILE, (p.returncode, p.stderr)
    no_traceback(p)
    assert message in p.stderr and "bad.jsonl:" in p.stderr, p.stderr


def test_decode_to_an_impossible_output_is_exit_7(tmp_path, cli):
    rec = tmp_path / "rec.log"
    write_recording(rec, cli)
    for out in ("/proc/cbla-no-such/out.jsonl", str(tmp_path)):
        p = cli("decode", rec, "-o", out)
        assert p.returncode == EXIT_FILE, (out, p.returncode, p.stderr)
        no_traceback(p)
    good = tmp_path / "good.jsonl"
    cli("decode", rec, "-o", good, check_rc=EXIT_OK)
    assert [json.loads(line)["kind"] for line in good.read_text().splitlines()] == ["heartbeat", "step_telemetry"]


def test_tree_json_over_its_own_recording_is_refused(tmp_path, cli):
    rec = tmp_path / "rec.jsonl"
    write_recording(rec, cli)
    before = rec.read_bytes()
    p = cli("tree", "1", "0", "--from", rec, "--json", rec)
    assert p.returncode == EXIT_USAGE and "would destroy" in p.stderr, p.stderr
    assert rec.read_bytes() == before


def victim_database(path) -> bytes:
    """Somebody else's SQLite database (not a recording): its bytes."""
    con = sqlite3.connect(path)
    with con:
        con.execute("CREATE TABLE accounts (name TEXT)")
        con.execute("INSERT INTO accounts VALUES ('precious')")
    con.close()
    return path.read_bytes()


@pytest.mark.parametrize("how", ["symlink", "hard link"])
@pytest.mark.parametrize("existing", [False, True])
def test_log_db_refuses_a_link_planted_while_sqlite_opens_it(tmp_path, how, existing, cli, monkeypatch):
    """The name is checked, then SQLite opens it by name: a link planted
    between the two (here: just before SQLite's open, by a wrapper around
    the real sqlite3.connect) must not make the log write into its target."""
    victim = tmp_path / "victim.db"
    before = victim_database(victim)
    out = tmp_path / "rec.db"
    if existing:  # a good recording of one's own, to be appended to
        write_recording(out, cli)
    real_connect = sqlite3.connect
    planted = []

    def connect_after_planting(database, *args, **kwargs):
        if os.fspath(database) == str(out) and not planted:
            if out.exists():
                out.unlink()
            if how == "symlink":
                out.symlink_to(victim)
            else:
                os.link(victim, out)
            planted.append(how)
        return real_connect(database, *args, **kwargs)

    monkeypatch.setattr(sqlite3, "connect", connect_after_planting)
    p = virtual_log(cli, "-o", out)
    monkeypatch.undo()
    assert planted == [how], "the race was forced"
    assert p.returncode == EXIT_FILE, (p.returncode, p.stderr)
    no_traceback(p)
    assert "was replaced while it was being opened" in p.stderr, p.stderr
    assert victim.read_bytes() == before, "the other database is untouched"
    con = sqlite3.connect(victim)
    assert [r[0] for r in con.execute("SELECT name FROM sqlite_master")] == ["accounts"]
    con.close()


def frames_in(path) -> list[tuple[int, bytes]]:
    with can.LogReader(str(path)) as r:
        return [(m.arbitration_id, bytes(m.data)) for m in r]


def test_log_db_appends_to_an_existing_recording(tmp_path, cli):
    """A good .db of one's own is used as python-can's writer used it: the
    new frames come after the old ones, committed by flush and stop."""
    from cbla.logging_ import flush_writer, open_writer

    out = tmp_path / "rec.db"
    write_recording(out, cli)
    old = frames_in(out)
    assert len(old) >= 2
    w = open_writer(out)
    sent = [can.Message(timestamp=200.0 + i, arbitration_id=0x100 + i, data=bytes([i, 1, 2])) for i in range(3)]
    w(sent[0])
    flush_writer(w)  # committed now: another reader sees it while the log runs
    assert frames_in(out) == [*old, (0x100, bytes([0, 1, 2]))]
    for m in sent[1:]:
        w(m)
    w.stop()
    assert frames_in(out) == [*old, *[(m.arbitration_id, bytes(m.data)) for m in sent]]
    assert os.stat(out).st_nlink == 1 and not out.is_symlink()


def test_log_db_over_a_file_that_is_no_database_is_exit_7(tmp_path, cli):
    out = tmp_path / "notes.db"
    out.write_bytes(b"these are my notes, not a database\n" * 50)
    before = out.read_bytes()
    p = virtual_log(cli, "-o", out)
    assert p.returncode == EXIT_FILE, (p.returncode, p.stderr)
    no_traceback(p)
    assert "cannot create" in p.stderr and "not a database" in p.stderr, p.stderr
    assert out.read_bytes() == before
