"""`cbla web` on the command line: help, and the errors it reports before
serving anything (layout file, busy port, no bus)."""

import argparse
import json
import socket

import pytest
from test_cli_support import REPO, bus_args, cli, free_port

from cbla.cli import EXIT_FILE, EXIT_NO_BUS, EXIT_USAGE, build_parser, exit_code_for, main
from cbla.errors import LayoutFileError
from cbla.web.state import load_layout


def web_parser():
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices["web"]


def test_help_explains_every_option(capsys):
    assert main(["web", "--help"]) == 0
    out = capsys.readouterr().out
    for action in web_parser()._actions:
        assert action.help and len(action.help) > 15, action.option_strings
        for opt in action.option_strings:
            assert opt in out, opt
    for words in ("--allow-config", "token", "loopback", "python-can .log", "someone entered"):
        assert words in out


def test_layout_from_a_scenario_and_from_a_table(tmp_path):
    row4 = load_layout(REPO / "scenarios" / "row4.json")
    assert sorted(row4) == [1, 2, 3, 4] and row4[2] == (1.2, 0.0)
    f = tmp_path / "layout.json"
    f.write_text(json.dumps({"7": [1, 2], "9": {"x": -3.5, "y": 0}}))
    assert load_layout(f) == {7: (1.0, 2.0), 9: (-3.5, 0.0)}


@pytest.mark.parametrize(
    "content,message",
    [
        ("{", "malformed layout"),
        ("[1, 2]", "JSON object"),
        ('{"x1": [0, 0]}', "position"),
        ('{"1": [0]}', "position"),
        ('{"1": [0, "a"]}', "position"),
        ('{"1": [0, NaN]}', "position"),
        ('{"0": [0, 0]}', "board id"),
        ('{"200": [0, 0]}', "board id"),
        ('{"1": [0, 0, 0]}', "position"),
    ],
)
def test_bad_layout_files_are_refused(tmp_path, content, message):
    f = tmp_path / "layout.json"
    f.write_text(content)
    with pytest.raises(LayoutFileError) as e:
        load_layout(f)
    assert exit_code_for(e.value) == EXIT_FILE and message in str(e.value)
    p = cli(*bus_args(free_port()), "web", "--layout", f, timeout=20)
    assert p.returncode == EXIT_FILE and message in p.stderr


def test_missing_layout_file(tmp_path):
    p = cli("web", "--layout", tmp_path / "nope.json", timeout=20)
    assert p.returncode == EXIT_FILE and "no such layout file" in p.stderr


def test_busy_port_and_missing_bus():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        busy = s.getsockname()[1]
        p = cli(*bus_args(free_port()), "web", "--port", busy, timeout=20)
        assert p.returncode == EXIT_USAGE and f"cannot listen on 127.0.0.1:{busy}" in p.stderr
    p = cli(*bus_args(free_port()), "web", "--port", free_port(), timeout=20)
    assert p.returncode == EXIT_NO_BUS and "cannot connect to socketcand" in p.stderr


@pytest.mark.parametrize(
    "args",
    [["--port", "0"], ["--port", "70000"], ["--push-interval", "0"], ["--keep-frames", "10"], ["--stale-after", "-1"]],
)
def test_bad_arguments(args):
    assert main(["web", *args]) == EXIT_USAGE
