"""`cbla commission`, `--dump` and `set-id` against the real simulator through
python-can's real socketcand client: a row of 8 boards commissioned from one
file, restarted, and read back."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest
from test_cli_support import REPO, bus_args, cli, free_port, sim_binary, stop, wait_port

from cbla.commission import InstallationFileError, load_installation_file, parse_installation, read_table

BOARDS = 8


def row_scenario(path: Path) -> Path:
    """8 boards in a row, all four nodes, no neighbours: what commissioning changes."""
    boards = [{"id": i, "position": [1.2 * (i - 1), 0]} for i in range(1, BOARDS + 1)]
    path.write_text(json.dumps({"name": "row8", "duration_s": 900, "boards": boards}))
    return path


def installation_toml(path: Path) -> Path:
    lines = [
        'name = "row of 8"',
        "[params.protocell]",
        "split_threshold = 300",
        "[params.tentacle]",
        "kga_window = 2",
        "",
    ]
    for i in range(1, BOARDS + 1):
        neighbours = [n for n in (i - 1, i + 1) if 1 <= n <= BOARDS]
        tentacles = 1 + i % 3  # 2, 3, 1, 2, ...
        nodes = ", ".join(['"protocell"'] + ['"tentacle"'] * tentacles)
        lines += [
            "[[boards]]",
            f"id = {i}",
            f'name = "row-{i}"',
            f"nodes = [{nodes}]",
            f"neighbours = {neighbours}",
            f"seed = {100 + i}",
        ]
        if i == 3:
            lines += ["[boards.params.protocell]", "idle_enabled = false", "telemetry_decimation = 5"]
    path.write_text("\n".join(lines) + "\n")
    return path


class Sim:
    """cbla-sim in real time on one run folder; restartable (the boards' stores stay)."""

    def __init__(self, scenario: Path, out: Path):
        self.scenario, self.out, self.port = scenario, out, free_port()
        self.proc: subprocess.Popen | None = None
        self.started = False

    def start(self) -> None:
        cmd = [str(sim_binary()), str(self.scenario), "--out", str(self.out), "--realtime", "--quiet"]
        cmd += ["--socketcand", f"127.0.0.1:{self.port}"]
        if self.started:
            cmd.append("--force")  # a restart on the same folder: its files replaced, its stores loaded
        self.started = True
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO)
        wait_port(self.port, self.proc)

    def stop(self) -> str:
        assert self.proc is not None
        stop(self.proc)
        return self.proc.stderr.read() if self.proc.stderr else ""


@pytest.fixture
def row(tmp_path):
    sim = Sim(row_scenario(tmp_path / "row8.json"), tmp_path / "run")
    sim.start()
    yield sim
    if sim.proc is not None and sim.proc.poll() is None:
        sim.stop()


def effective(doc: dict, board: dict, node: str) -> dict:
    """The values a dumped installation gives one node (top level, then the board's)."""
    kind = "protocell" if node == "protocell" else "tentacle"
    out = dict(doc.get("params", {}).get(kind, {}))
    for group in (kind, node):
        out.update(board.get("params", {}).get(group, {}))
    return out


def test_a_row_of_8_is_commissioned_restarted_and_read_back(row, tmp_path):
    inst_file = installation_toml(tmp_path / "installation.toml")
    first = cli(*bus_args(row.port), "commission", inst_file, timeout=120, check_rc=0)
    assert first.stdout.count("written") >= BOARDS, first.stdout
    assert "restart" in first.stdout
    # Nothing changes the second time: nothing is written.
    again = cli(*bus_args(row.port), "commission", inst_file, timeout=120, check_rc=0)
    assert "written: " not in again.stdout and again.stdout.count("unchanged") >= BOARDS, again.stdout

    # Restart every board (the simulator) on the same run folder: their stores bring the installation back.
    err = row.stop()
    assert "installation from" not in err  # the first run ran the scenario's identity
    row.start()
    boards = cli(*bus_args(row.port), "boards", "--json", timeout=60, check_rc=0)
    heard = json.loads(boards.stdout)
    assert sorted(heard) == [str(i) for i in range(1, BOARDS + 1)]
    assert heard["3"]["name"] == "row-3" and heard["3"]["nodes"] == ["protocell", "tentacle1"]
    # Parameters of the Tentacles fitted only now are set by a second pass.
    cli(*bus_args(row.port), "commission", inst_file, timeout=120, check_rc=0)

    dump = tmp_path / "dump.toml"
    cli(*bus_args(row.port), "commission", "--dump", dump, timeout=120, check_rc=0)
    doc = read_table(dump)  # TOML
    want = load_installation_file(inst_file)
    got = {b["id"]: b for b in doc["boards"]}
    assert sorted(got) == list(range(1, BOARDS + 1))
    for e in want.boards:
        b = got[e.id]
        assert b["name"] == e.name
        assert b["nodes"] == ["protocell"] + ["tentacle"] * (e.tentacles or 0)
        assert b["neighbours"] == e.neighbours
        assert b["seed"] == e.seed
        for index, node in enumerate(["protocell", "tentacle1", "tentacle2", "tentacle3"][: 1 + (e.tentacles or 0)]):
            values = effective(doc, b, node)
            for k, v in want.node_params(e, index).items():
                assert values[k] == pytest.approx(v), (e.id, node, k)
    # The dump is an installation file: applying it changes nothing.
    same = cli(*bus_args(row.port), "commission", dump, timeout=120, check_rc=0)
    assert "written: " not in same.stdout, same.stdout
    assert "0 written" in same.stdout


def test_set_id_needs_confirmation_and_refuses_an_id_in_use(row):
    in_use = cli(*bus_args(row.port), "set-id", "2", "3", "--yes", timeout=60)
    assert in_use.returncode == 8 and "REASON_ID_IN_USE" in in_use.stderr, in_use.stderr
    unconfirmed = cli(*bus_args(row.port), "set-id", "2", "42", timeout=60)  # no terminal, no --yes
    assert unconfirmed.returncode == 2 and "--yes" in unconfirmed.stderr
    done = cli(*bus_args(row.port), "set-id", "2", "42", "--yes", timeout=60, check_rc=0)
    assert "board 42 from its next start" in done.stdout
    row.stop()
    row.start()
    heard = json.loads(cli(*bus_args(row.port), "boards", "--json", timeout=60, check_rc=0).stdout)
    assert "42" in heard and "2" not in heard


@pytest.mark.parametrize(
    "data, message",
    [
        ({"boards": [{"id": 1, "neighbors": [2]}]}, "did you mean 'neighbours'"),
        ({"boards": [{"id": 1, "params": {"tentacle": {"kga_windw": 2}}}]}, "did you mean 'kga_window'"),
        ({"boards": [{"id": 1, "params": {"tentacles": {}}}]}, "did you mean 'tentacle'"),
        ({"boards": [{"id": 1}, {"id": 1}]}, "listed twice"),
        ({"boards": [{"id": 1, "neighbours": [1]}]}, "not itself"),
        ({"boards": [{"id": 1, "nodes": ["protocell", "protocell"]}]}, "at most one protocell"),
        ({"boards": [{"id": 1, "name": "x" * 17}]}, "16 printable"),
        ({"boards": [{"id": 128}]}, "1..127"),
        ({"boards": []}, "non-empty"),
    ],
)
def test_bad_installation_files_are_refused_with_the_reason(data, message):
    with pytest.raises(InstallationFileError, match=message):
        parse_installation(data)


def test_a_scenario_file_is_an_installation_file():
    inst = load_installation_file(REPO / "scenarios" / "row4.json")
    assert [b.id for b in inst.boards] == [1, 2, 3, 4]
    assert inst.boards[1].neighbours == [1, 3]
    assert inst.boards[0].position == (0.0, 0.0)
