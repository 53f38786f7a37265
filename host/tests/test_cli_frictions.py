"""The small frictions of issue 21, each against the real CLI (and, where a
bus is needed, the real simulator through python-can's socketcand client)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import pytest
from test_cli_support import REPO, bus_args, cli, sim_binary, simulator

from cbla.cli import EXIT_FILE, EXIT_INTERFACE, EXIT_OK, EXIT_UNKNOWN, EXIT_USAGE


def test_a_misspelt_bus_option_is_refused_with_the_valid_ones():
    p = cli("--bus-kwargs", "host=127.0.0.1", "prot=29611", "boards")
    assert p.returncode == EXIT_INTERFACE
    assert "prot" in p.stderr and "did you mean 'port'" in p.stderr and "tcp_tune" in p.stderr, p.stderr


def test_a_boolean_parameter_takes_true_or_false():
    p = cli("config", "set", "1", "0", "idle_enabled=maybe")
    assert p.returncode == EXIT_USAGE and "true or false" in p.stderr, p.stderr
    p = cli("config", "set", "1", "0", "idle_enabled=2")
    assert p.returncode == EXIT_USAGE and "true or false" in p.stderr, p.stderr


def test_a_misspelt_parameter_gets_a_suggestion():
    p = cli("config", "set", "1", "0", "kga_windw=2")
    assert p.returncode == EXIT_UNKNOWN and "did you mean 'kga_window'" in p.stderr, p.stderr


def test_nodes_by_name_and_a_misspelt_name():
    p = cli("config", "get", "1", "tentacel2")
    assert p.returncode == EXIT_USAGE and "did you mean 'tentacle2'" in p.stderr, p.stderr
    assert "protocell (0)" in cli("config", "get", "--help").stdout


def test_log_refuses_a_format_it_cannot_read_back(tmp_path):
    p = cli("log", "-o", tmp_path / "x.txt", "--duration", "1")
    assert p.returncode == EXIT_USAGE and "cannot read it back" in p.stderr, p.stderr
    assert not (tmp_path / "x.txt").exists()


def test_a_run_that_ends_before_the_walk_prints_no_empty_wake_order(tmp_path):
    p = subprocess.run(
        [str(sim_binary()), "row4", "--out", str(tmp_path / "run"), "--duration", "20"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 0, p.stderr
    assert "occupant 1 would enter at 300.0 s: the run ended at 20.0 s" in p.stdout, p.stdout
    assert "in this order" not in p.stdout


def test_cbla_sim_finds_the_build_from_the_repository_root(tmp_path):
    if not (REPO / "build" / "native" / "cbla-sim").exists():
        pytest.skip("no build/native/cbla-sim in this checkout")
    env = {k: v for k, v in os.environ.items() if k != "CBLA_BUILD_DIR"}
    env["PATH"] = os.path.dirname(sys.executable)  # no cbla-sim on it
    p = subprocess.run(
        [sys.executable, "-m", "cbla.cli", "sim", "exp1", "--out", str(tmp_path / "run"), "--duration", "1", "--quiet"],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "run" / "summary.json").exists()
    elsewhere = subprocess.run(
        [sys.executable, "-m", "cbla.cli", "sim", "exp1", "--out", str(tmp_path / "r2")],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert elsewhere.returncode == EXIT_FILE and "make build" in elsewhere.stderr


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    with simulator(tmp_path_factory.mktemp("frictions") / "run", "exp2", duration=300) as (port, _proc):
        time.sleep(1.2)  # the first heartbeats
        yield port


def test_json_shows_booleans_and_whole_numbers(sim):
    p = cli(*bus_args(sim), "config", "get", "1", "tentacle1", "--json", check_rc=EXIT_OK)
    reply = json.loads(p.stdout)
    assert reply["node"] == 1
    assert reply["values"]["idle_enabled"] is True
    assert isinstance(reply["values"]["kga_window"], int) and not isinstance(reply["values"]["kga_window"], bool)
    assert isinstance(reply["values"]["ridge"], float)


@pytest.mark.parametrize(
    "command",
    [
        ["config", "get", "9", "0", "--timeout", "1", "--retries", "10"],
        ["tree", "9", "0", "--timeout", "3", "--retries", "2"],
    ],
)
def test_a_board_not_on_the_bus_fails_at_once(sim, command):
    start = time.monotonic()
    p = cli(*bus_args(sim), *command)
    took = time.monotonic() - start
    assert p.returncode == EXIT_UNKNOWN, p.stderr
    assert "board 9 is not on the bus" in p.stderr and "boards heard: [1]" in p.stderr, p.stderr
    # Every try waited out would be 9 s or more; one heartbeat period is enough to know.
    assert took < 6.0, took


def test_the_boards_table_fits_the_terminal(sim):
    for width in (80, 120):
        env = dict(os.environ, COLUMNS=str(width))
        p = subprocess.run(
            [sys.executable, "-m", "cbla.cli", *bus_args(sim), "boards", "--wait", "1.5"],
            capture_output=True,
            text=True,
            env=env,
            timeout=60,
        )
        assert p.returncode == EXIT_OK, p.stderr
        widest = max(len(line) for line in p.stdout.splitlines())
        assert widest <= width, (width, widest, p.stdout)
        assert "P" in p.stdout and "T1" in p.stdout
