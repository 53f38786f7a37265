"""The host library raises exceptions that name what happened (cbla.errors);
only cbla.cli.main turns them into the documented exit codes. Library calls
run for real here: python-can's `virtual` bus, real protobuf replies, real
recordings, a real executable on PATH for `cbla sim`."""

import inspect
import os
import re
import stat

import can
import pytest

import cbla.bus as cbus
from cbla import config, errors, logging_, simulator, transport
from cbla.bus import ids, pb
from cbla.cli import (
    EXIT_CODES,
    EXIT_ERROR,
    EXIT_FILE,
    EXIT_INTERFACE,
    EXIT_REJECTED,
    EXIT_TIMEOUT,
    EXIT_UNKNOWN,
    EXIT_USAGE,
    exit_code_for,
    main,
)
from cbla.requester import Requester
from cbla.transport import BusOptions

ERROR_CLASSES = [
    c
    for _, c in inspect.getmembers(errors, inspect.isclass)
    if issubclass(c, errors.CblaError) and c is not errors.CblaError
]


@pytest.mark.parametrize("cls", ERROR_CLASSES, ids=lambda c: c.__name__)
def test_every_library_error_has_a_documented_exit_code(cls):
    error = cls("x", 0) if issubclass(cls, errors.ReplyRejected) else cls("x")
    assert exit_code_for(error) in {row.code for row in EXIT_CODES} - {EXIT_ERROR}


def test_the_library_carries_no_exit_codes():
    for cls in ERROR_CLASSES:
        assert not hasattr(cls("x", 0) if issubclass(cls, errors.ReplyRejected) else cls("x"), "code"), cls


def reply(reason: int):
    return pb.ConfigReply(node=0, accepted=False, reason=reason, param=3, reason_text="no")


def test_a_refusal_names_its_reason_and_unknown_names_win_over_rejected():
    with pytest.raises(errors.ReplyRejected) as e:
        config.check_reply(reply(pb.REASON_OUT_OF_RANGE))
    assert type(e.value) is errors.ReplyRejected and e.value.reason == pb.REASON_OUT_OF_RANGE
    assert exit_code_for(e.value) == EXIT_REJECTED
    for reason in (pb.REASON_UNKNOWN_NODE, pb.REASON_UNKNOWN_PARAM):
        with pytest.raises(errors.UnknownOnBoard) as e:
            config.check_reply(reply(reason))
        assert isinstance(e.value, errors.ReplyRejected) and e.value.reason == reason
        assert exit_code_for(e.value) == EXIT_UNKNOWN


def test_bad_bus_options_are_named():
    with pytest.raises(errors.InterfaceError, match="unknown interface 'nope'"):
        transport.open_bus(BusOptions(interface="nope"))
    with pytest.raises(errors.InterfaceError, match="port must be 1..65535"):
        transport.open_bus(BusOptions(kwargs={"port": 29536.5}))
    with pytest.raises(errors.UsageError, match="key=value"):
        transport.parse_bus_kwargs(["=1"])
    with pytest.raises(errors.UsageError, match="--host-id must be 1..127"):
        BusOptions(host_id=0)


def test_an_unanswered_request_on_a_real_bus_is_a_board_timeout():
    with can.Bus(interface="virtual", channel="test_errors_timeout") as bus:
        req = Requester(bus, 126)
        with pytest.raises(errors.BoardTimeout, match="board 9 did not answer CONFIG_GET") as e:
            config.request_reply(req, ids.Kind.CONFIG_GET, 9, pb.ConfigGet(node=0), 0, 0.05, 1)
    assert exit_code_for(e.value) == EXIT_TIMEOUT


def test_a_board_using_the_host_id_is_named(capsys):
    with (
        can.Bus(interface="virtual", channel="test_errors_host_id") as bus,
        can.Bus(interface="virtual", channel="test_errors_host_id") as board,
    ):
        req = Requester(bus, 5)
        for f in cbus.message_frames(pb.Heartbeat(uptime_s=1), source=5, destination=0, transfer_id=0):
            board.send(f.to_can())
        with pytest.raises(errors.HostIdInUse) as e:
            config.request_reply(req, ids.Kind.CONFIG_GET, 9, pb.ConfigGet(node=0), 0, 0.2, 0)
    assert exit_code_for(e.value) == EXIT_USAGE


def test_main_maps_what_the_library_raises_to_the_documented_codes(capsys):
    # Nothing answers on a virtual bus: the library raises NoBoardHeard / BoardTimeout.
    assert main(["-i", "virtual", "-c", "test_errors_main", "boards", "--wait", "0.1"]) == EXIT_TIMEOUT
    assert "cbla: error: no board heard within 0.1 s" in capsys.readouterr().err
    assert (
        main(
            [
                "-i",
                "virtual",
                "-c",
                "test_errors_main",
                "config",
                "get",
                "1",
                "0",
                "--timeout",
                "0.05",
                "--retries",
                "0",
            ]
        )
        == EXIT_TIMEOUT
    )
    assert "did not answer" in capsys.readouterr().err
    assert main(["-i", "nope", "boards"]) == EXIT_INTERFACE
    assert main(["config", "get", "0", "0"]) == EXIT_UNKNOWN


def test_a_cut_recording_is_a_truncated_recording(tmp_path):
    blf = tmp_path / "s.blf"
    with can.Logger(str(blf)) as w:
        for k in range(2000):
            for f in cbus.message_frames(pb.Heartbeat(uptime_s=k), 3, 0, k % 32):
                w.on_message_received(
                    can.Message(timestamp=k * 0.01, arbitration_id=f.id, is_extended_id=True, data=f.data)
                )
    cut = tmp_path / "cut.blf"
    cut.write_bytes(blf.read_bytes()[: blf.stat().st_size // 2])
    with pytest.raises(errors.TruncatedRecording) as e:
        list(logging_.iter_records(cut))
    assert exit_code_for(e.value) == EXIT_FILE
    with pytest.raises(errors.RecordingError, match="no such file"):
        list(logging_.iter_records(tmp_path / "none.blf"))


# ------------------------------------------------------------------ finding cbla-sim
def fake_sim(folder, status: int):
    """An executable named cbla-sim that prints its arguments and exits with `status`."""
    folder.mkdir(parents=True, exist_ok=True)
    exe = folder / simulator.SIM_NAME
    exe.write_text(f'#!/bin/sh\necho "fake sim: $*"\nexit {status}\n')
    exe.chmod(exe.stat().st_mode | stat.S_IXUSR)
    return exe


def test_cbla_sim_from_the_option_the_environment_or_path(tmp_path, monkeypatch):
    monkeypatch.delenv(simulator.BUILD_DIR_ENV, raising=False)
    monkeypatch.chdir(tmp_path)  # no build/native here
    monkeypatch.setenv("PATH", str(tmp_path / "empty"))
    with pytest.raises(errors.SimulatorNotFound) as e:
        simulator.find_simulator()
    for how in ("--build-dir", simulator.BUILD_DIR_ENV, "PATH"):
        assert how in str(e.value)
    on_path = fake_sim(tmp_path / "bin", 0)
    monkeypatch.setenv("PATH", str(on_path.parent))
    assert simulator.find_simulator() == on_path
    # build/native of the current folder (the repository root) comes before PATH.
    root_build = fake_sim(tmp_path / "build" / "native", 0)
    assert simulator.find_simulator() == root_build
    built = fake_sim(tmp_path / "build", 0)
    monkeypatch.setenv(simulator.BUILD_DIR_ENV, str(built.parent))
    assert simulator.find_simulator() == built
    explicit = fake_sim(tmp_path / "other", 0)
    assert simulator.find_simulator(explicit.parent) == explicit
    # An explicit folder without the binary is an error, not a silent fall-back to PATH.
    with pytest.raises(errors.SimulatorNotFound, match="--build-dir"):
        simulator.find_simulator(tmp_path / "empty")
    monkeypatch.setenv(simulator.BUILD_DIR_ENV, str(tmp_path / "empty"))
    with pytest.raises(errors.SimulatorNotFound, match=re.escape(f"${simulator.BUILD_DIR_ENV}")):
        simulator.find_simulator()


def test_cbla_sim_runs_the_binary_and_passes_its_status(tmp_path, monkeypatch, capfd):
    monkeypatch.delenv(simulator.BUILD_DIR_ENV, raising=False)
    monkeypatch.chdir(tmp_path)
    exe = fake_sim(tmp_path / "build", 4)
    assert main(["sim", "--build-dir", str(exe.parent), "exp2", "--out", "run"]) == 4
    assert "fake sim: exp2 --out run" in capfd.readouterr().out
    monkeypatch.setenv("PATH", str(tmp_path / "empty"))
    assert main(["sim", "exp2"]) == EXIT_FILE
    assert "cbla-sim not found" in capfd.readouterr().err


def test_sim_help_names_no_machine_path(capsys):
    assert main(["sim", "--help"]) == 0
    out = capsys.readouterr().out
    assert os.path.expanduser("~") not in out and os.getcwd() not in out
    assert not re.search(r"(^|[\s`(])/\w", out), out
