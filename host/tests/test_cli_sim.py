"""The CLI against the real simulator: `cbla-sim exp2 --realtime --socketcand`.

One simulator run serves the whole module (keeps the suite short). Tests that
compare with the run folder (steps.csv, trees/) come last: they stop the
simulator so its files are complete. Skipped only when cbla-sim is not built.
"""

import csv
import json
import math
import signal
import subprocess
import sys
import time

import pytest
from test_cli_support import REPO, bus_args, cli, cli_bg, run_simulator, sim_binary, simulator, stop

from cbla.cli import EXIT_INTERRUPTED, EXIT_OK, EXIT_REJECTED, EXIT_UNKNOWN
from cbla.records import NODE_NAMES, mode_name

pytestmark = pytest.mark.skipif(
    not sim_binary().exists(), reason=f"cbla-sim not built at {sim_binary()} (set CBLA_BUILD_DIR)"
)


class Session:
    def __init__(self, tmp):
        self.tmp = tmp
        self.run = tmp / "run"
        self.ctx = simulator(self.run, "exp2", duration=120)
        self.port, self.proc = self.ctx.__enter__()
        self.stopped = False
        self.artifacts = {}

    def args(self):
        return bus_args(self.port)

    def stop(self):
        if not self.stopped:
            self.stopped = True
            self.ctx.__exit__(None, None, None)
        assert (self.run / "steps.csv").exists(), "cbla-sim wrote no steps.csv"


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    s = Session(tmp_path_factory.mktemp("sim"))
    time.sleep(1.0)  # let boards send their first heartbeats
    yield s
    if not s.stopped:
        s.ctx.__exit__(None, None, None)


def scenario_boards() -> list[int]:
    sc = json.loads((REPO / "scenarios" / "exp2.json").read_text())
    return sorted(int(b["id"]) for b in sc["boards"])


def records(path):
    p = cli("decode", path, check_rc=EXIT_OK)
    return [json.loads(line) for line in p.stdout.splitlines()]


def config_get(sim, board, node):
    p = cli(*sim.args(), "config", "get", board, node, "--json", check_rc=EXIT_OK)
    return json.loads(p.stdout)


def test_boards_lists_every_simulated_board(sim):
    p = cli(*sim.args(), "boards", "--wait", "2.5", "--json", check_rc=EXIT_OK)
    boards = json.loads(p.stdout)
    assert sorted(int(b) for b in boards) == scenario_boards()
    for b in boards.values():
        assert b["heartbeat"] is not None
        assert any(mode_name(m) in ("idle", "active") for m in b["heartbeat"]["engine_mode"])
        # The loss counters (exp2's bus loses nothing; the soak counts real losses).
        for key in ("ir_shares_missed", "can_tx_aborted", "can_bus_off_events", "can_rx_lost"):
            assert b["heartbeat"][key] == 0, key
    table = cli(*sim.args(), "boards", "--wait", "1.5", check_rc=EXIT_OK).stdout
    for bid in scenario_boards():
        assert f"│ {bid} " in table
    assert "IR" in table and "missed" in table and "abort/" in table


def test_log_records_decodable_telemetry(sim):
    out = sim.tmp / "session.blf"
    cli(*sim.args(), "log", "-o", out, "--duration", "4", "--no-status", check_rc=EXIT_OK)
    recs = records(out)
    tele = [r for r in recs if r["kind"] == "step_telemetry"]
    assert tele and {r["source"] for r in recs if r["kind"] == "heartbeat"} == set(scenario_boards())
    sim.artifacts["session"] = tele


def test_config_set_changes_the_engine(sim):
    board = scenario_boards()[0]
    before = config_get(sim, board, 0)
    assert len(before["values"]) == 21  # every ParamId
    p = cli(*sim.args(), "config", "set", board, 0, "epsilon_min=0.05", "epsilon_max=0.05", "--json", check_rc=EXIT_OK)
    reply = json.loads(p.stdout)
    assert reply["accepted"] and math.isclose(reply["values"]["epsilon_max"], 0.05, rel_tol=1e-6)
    assert reply["config_version"] != before["config_version"]
    after = config_get(sim, board, 0)
    assert math.isclose(after["values"]["epsilon_min"], 0.05, rel_tol=1e-6)
    assert math.isclose(after["values"]["epsilon_max"], 0.05, rel_tol=1e-6)
    # other parameters untouched
    for k, v in before["values"].items():
        if k not in ("epsilon_min", "epsilon_max"):
            assert after["values"][k] == v, k
    # telemetry of that node now shows the forced exploration rate
    out = sim.tmp / "after_set.log"
    cli(*sim.args(), "log", "-o", out, "--duration", "3", "--no-status", check_rc=EXIT_OK)
    tele = [
        r["message"]
        for r in records(out)
        if r["kind"] == "step_telemetry" and r["source"] == board and r["message"]["node"] == 0
    ]
    assert tele, "no telemetry from the node after the set"
    eps = [m["epsilon"] for m in tele if not m["idle"]]  # idle steps do not explore by epsilon
    assert all(math.isclose(e, 0.05, rel_tol=1e-5) for e in eps), eps


def test_out_of_range_set_is_rejected_and_nothing_changes(sim):
    board = scenario_boards()[0]
    before = config_get(sim, board, 1)
    p = cli(*sim.args(), "config", "set", board, 1, "ridge=0.5", "split_threshold=1")
    assert p.returncode == EXIT_REJECTED, p.stderr
    assert "split_threshold" in p.stderr  # the board's reason is shown
    after = config_get(sim, board, 1)
    assert after["values"] == before["values"]
    assert after["config_version"] == before["config_version"]


def test_a_refusal_reaches_the_cli_whole(sim):
    """The longest range texts fit the reply's 48 bytes: printed to the last bracket."""
    board = scenario_boards()[0]
    for name, text in (
        ("split_lock_steps", "split_lock_steps: an integer in [0, 60000]"),
        ("idle_min_active_steps", "idle_min_active_steps: an integer in [0, 60000]"),
    ):
        p = cli(*sim.args(), "config", "set", board, 1, f"{name}=70000")
        assert p.returncode == EXIT_REJECTED, p.stderr
        assert text in p.stderr, p.stderr


def test_unknown_node_on_a_real_board(tmp_path):
    # A board with a Protocell only: its Tentacle slots are absent, and a
    # request for one of them gets the board's "no such node" answer. (exp2's
    # board has every slot populated, so this test runs its own simulator.)
    lone = tmp_path / "lone.json"
    lone.write_text(
        json.dumps(
            {
                "name": "lone",
                "duration_s": 60,
                "seed": 1,
                "idle": True,
                "boards": [{"id": 1, "nodes": ["protocell"]}],
                "bus": {"enabled": True},
            }
        )
    )
    with simulator(tmp_path / "run", str(lone), duration=60) as (port, _proc):
        time.sleep(1.0)
        boards = json.loads(cli(*bus_args(port), "boards", "--wait", "1.5", "--json", check_rc=EXIT_OK).stdout)
        modes = boards["1"]["heartbeat"]["engine_mode"]
        assert mode_name(modes[0]) in ("idle", "active")
        assert all(mode_name(m) == "absent" for m in modes[1:4]), modes
        p = cli(*bus_args(port), "config", "get", 1, 1, "--retries", "1")
        assert p.returncode == EXIT_UNKNOWN, p.stderr


def test_tree_fetch(sim):
    board = scenario_boards()[0]
    out = sim.tmp / "tree.json"
    rec = cli_bg(*sim.args(), "log", "-o", sim.tmp / "with_tree.asc", "--no-status")
    time.sleep(1.5)
    p = cli(*sim.args(), "tree", board, 0, "--json", out, check_rc=EXIT_OK)
    time.sleep(0.5)
    assert stop(rec) == EXIT_OK
    dump = json.loads(out.read_text())
    assert dump["board"] == board and dump["node"] == 0
    assert len(dump["regions"]) == dump["regions"][0]["region_count"]
    assert [r["region_index"] for r in dump["regions"]] == list(range(len(dump["regions"])))
    assert "region 0" in p.stdout
    assert "SM = [ambient_light, ir, led_duty]" in p.stdout  # exp2: one board, no neighbours
    # A Tentacle has had a handful of 12.5 s steps: fewer exemplars than its model has inputs.
    young = cli(*sim.args(), "tree", board, "tentacle1", check_rc=EXIT_OK)
    assert "under-determined" in young.stdout and "coeffs" not in young.stdout, young.stdout
    # the same dump, read back from the recording made meanwhile
    again = sim.tmp / "tree_from_log.json"
    cli("tree", board, 0, "--from", sim.tmp / "with_tree.asc", "--json", again, check_rc=EXIT_OK)
    assert json.loads(again.read_text())["regions"] == dump["regions"]
    sim.artifacts["tree"] = dump


def test_config_set_from_a_parameter_file(sim):
    board = scenario_boards()[0]
    f = sim.tmp / "p.toml"
    f.write_text("[params]\nridge = 0.002\nidle_window = 12\n")
    cli(*sim.args(), "config", "set", board, 2, "--file", f, check_rc=EXIT_OK)
    got = config_get(sim, board, 2)
    assert math.isclose(got["values"]["ridge"], 0.002, rel_tol=1e-6) and got["values"]["idle_window"] == 12


def test_python_can_logger_and_cbla_log_agree(sim):
    ours = cli_bg(*sim.args(), "log", "-o", sim.tmp / "ours.blf", "--no-status")
    theirs = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "can.logger",
            *bus_args(sim.port),
            "-f",
            str(sim.tmp / "theirs.log"),
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    time.sleep(5)
    assert stop(ours) == EXIT_OK
    stop(theirs, signal.SIGINT)
    a, b = records(sim.tmp / "ours.blf"), records(sim.tmp / "theirs.log")

    def keys(rs):
        return [(r["kind"], r["source"], r["transfer_id"], json.dumps(r["message"], sort_keys=True)) for r in rs]

    ka, kb = keys(a), keys(b)
    # The two recorders attached at different moments (and BLF keeps its own
    # time base), so align the streams on content, then compare the overlap.
    if kb[0] in ka:
        ka = ka[ka.index(kb[0]) :]
    else:
        assert ka[0] in kb, "the recordings share no message"
        kb = kb[kb.index(ka[0]) :]
    n = min(len(ka), len(kb)) - 3  # either may stop a few frames earlier
    assert n > 20
    assert ka[:n] == kb[:n]
    assert {k[0] for k in ka[:n]} >= {"heartbeat", "step_telemetry", "ir_share"}


# ---- these stop the simulator and compare with its run folder ----


def test_decoded_telemetry_matches_steps_csv(sim):
    tele = sim.artifacts.get("session")
    if not tele:
        pytest.fail("test_log_records_decodable_telemetry did not run")
    sim.stop()
    rows = {}
    with open(sim.run / "steps.csv", newline="") as f:
        for row in csv.DictReader(f):
            rows[(int(row["board"]), row["node"], int(row["step"]))] = row
    matched = 0
    for r in tele:
        m = r["message"]
        found = rows.get((r["source"], NODE_NAMES[m["node"]], m["step"]))
        assert found is not None, f"telemetry step not in steps.csv: {r}"
        row = found
        for k in ("error", "mean_error", "action_value", "best_action_value", "reward", "epsilon"):
            assert math.isclose(float(row[k]), m[k], rel_tol=2e-4, abs_tol=1e-6), (k, row[k], m[k])
        assert int(row["region"]) == m["region"] and int(row["region_count"]) == m["region_count"]
        assert int(row["idle"]) == int(m["idle"])
        assert math.isclose(float(row["m0"]), m["m"][0], rel_tol=2e-4, abs_tol=1e-6)
        for i, s in enumerate(m["s"][:5]):
            assert math.isclose(float(row[f"s{i}"]), s, rel_tol=2e-4, abs_tol=1e-6)
        matched += 1
    assert matched == len(tele) > 0


def test_tree_agrees_with_the_simulator_snapshot(sim):
    dump = sim.artifacts.get("tree")
    if not dump:
        pytest.fail("test_tree_fetch did not run")
    sim.stop()
    snap = json.loads((sim.run / "trees" / f"{dump['board']}_protocell.json").read_text())
    final = {int(r["id"]): r for r in snap["regions"]}
    # Splits are permanent, so the final snapshot holds every region of the
    # earlier dump with the same parent, children, split dimension and value.
    for r in dump["regions"]:
        rid = r["region_id"]
        assert rid in final, f"region {rid} missing from the snapshot"
        s = final[rid]
        assert s["parent"] == r["parent"]  # the root's parent is none (null) in both
        if not r.get("is_leaf"):
            assert not s["leaf"]
            assert (s["left"], s["right"], s["split_dim"]) == (r["left"], r["right"], r["split_dim"])
            assert math.isclose(s["split_value"], r["split_value"], rel_tol=1e-6, abs_tol=1e-7)
    assert len(final) >= len(dump["regions"])
    # The host names the dump's variables as the board does (the snapshot's `inputs`).
    assert dump["inputs"] == snap["inputs"]
    for r in dump["regions"]:
        if r["is_leaf"]:
            assert r["under_determined"] == (r["exemplar_count"] < len(snap["inputs"]) + 1)
        else:
            assert r["split_variable"] == snap["inputs"][r["split_dim"]]


def test_plot_a_bus_recording_of_the_simulator(sim):
    sim.stop()
    pytest.importorskip("cbla.figures")
    p = cli("plot", sim.tmp / "session.blf", "--out", sim.tmp / "fig_log", timeout=120)
    assert p.returncode == EXIT_OK, p.stderr
    assert any((sim.tmp / "fig_log").iterdir())


def test_plot_a_simulator_run_folder(tmp_path):
    pytest.importorskip("cbla.figures")
    run = tmp_path / "run"
    run_simulator("exp1", run, 20)
    p = cli("plot", run, "--out", tmp_path / "fig", timeout=120)
    assert p.returncode == EXIT_OK, p.stderr
    assert any(f.suffix == ".png" for f in (tmp_path / "fig").iterdir())


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_cbla_sim_stopped_by_a_signal_lets_the_simulator_write_its_files(tmp_path, sig):
    # The signal goes to `cbla sim` alone (as from `kill`, or a supervisor):
    # it must pass it on and wait, not kill cbla-sim before summary.json is
    # out; the status is the simulator's for a stopped run (130).
    run = tmp_path / "run"
    p = cli_bg("sim", "exp2", "--out", run, "--realtime", "--quiet")
    deadline = time.monotonic() + 20
    while not (run / "steps.csv").exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    time.sleep(1.0)
    assert stop(p, sig) == EXIT_INTERRUPTED, p.stderr.read() if p.stderr else ""
    summary = json.loads((run / "summary.json").read_text())
    assert summary["scenario"] == "exp2" and 0 < summary["duration_s"] < 60
