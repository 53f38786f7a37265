"""`cbla web` in a real browser: headless Chromium (Debian) driven by Selenium
against the real `cbla web` on the real simulator (`cbla-sim --realtime
--socketcand`), a row of four clusters whose walker passes at 20 s.

One simulator run serves the module (about a minute). The tests run in file
order along the run: the board list, the Protocell of board 1 resting and
waking after the walker (screenshot), tree, configuration, access, download,
and last the simulator stopping (stale boards, bus lost). Set
CBLA_WEB_SCREENSHOT=docs/images/web.png to refresh the README's picture.
"""

import json
import math
import os
import re
import shutil
import signal
import time
import urllib.error
import urllib.request

import pytest
from test_cli_support import REPO, bus_args, cli, sim_binary, simulator, stop
from web_support import WebServer, chrome, short_row_scenario, wait_for

from cbla.cli import EXIT_OK, EXIT_REJECTED
from cbla.records import NODE_NAMES

pytestmark = pytest.mark.skipif(
    not sim_binary().exists(), reason=f"cbla-sim not built at {sim_binary()} (set CBLA_BUILD_DIR)"
)

WALK_AT_S = 20.0
DURATION_S = 70.0
OTHER_HOST = "125"  # the CLI's requests, so its replies are not the page's


class Live:
    pass


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    from selenium.webdriver.common.by import By

    tmp = tmp_path_factory.mktemp("web")
    lv = Live()
    lv.tmp = tmp
    lv.scenario = short_row_scenario(tmp / "row4_early.json", WALK_AT_S, DURATION_S)
    lv.board_ids = sorted(b["id"] for b in json.loads(lv.scenario.read_text())["boards"])
    lv.positions = {b["id"]: b["position"] for b in json.loads(lv.scenario.read_text())["boards"]}
    lv.run = tmp / "run"
    servers, driver = [], None
    with simulator(lv.run, str(lv.scenario), duration=None) as (lv.sim_port, lv.sim):
        try:
            lv.t0 = time.monotonic()  # --realtime: simulated seconds since about now
            lv.cfg = WebServer(lv.sim_port, "--allow-config", "--layout", str(lv.scenario), "--stale-after", "1.5")
            servers.append(lv.cfg)
            lv.ro = WebServer(lv.sim_port, "--layout", str(lv.scenario))
            servers.append(lv.ro)
            lv.downloads = tmp / "downloads"
            lv.downloads.mkdir()
            driver = lv.driver = chrome(lv.downloads)
            driver.get(lv.cfg.url)  # the printed URL, with the token
            lv.By = By
            lv.seen = {}
            yield lv
        finally:
            if driver is not None:
                driver.quit()
            for s in servers:
                s.stop()


def sim_time(lv) -> float:
    return time.monotonic() - lv.t0


def js(lv, script, *args):
    return lv.driver.execute_script(script, *args)


def tiles(lv) -> dict:
    return js(
        lv,
        """return [...document.querySelectorAll('.board')].map(b => ({
        id: +b.dataset.board, cls: b.className, col: b.style.gridColumn, row: b.style.gridRow,
        nodes: [...b.querySelectorAll('.node')].map(n => [n.querySelector('.node-name').textContent, n.dataset.mode]),
        counters: Object.fromEntries([...b.querySelectorAll('td[data-key]')].map(c => [c.dataset.key, c.textContent]))
    }))""",
    )


def node_mode(lv, board: int, node: int):
    return js(
        lv,
        f'const n = document.querySelector(\'.node[data-board="{board}"][data-node="{node}"]\');'
        "return n ? n.dataset.mode : null;",
    )


def cli_json(lv, *args):
    p = cli(*bus_args(lv.sim_port), "--host-id", OTHER_HOST, *args, check_rc=EXIT_OK)
    return json.loads(p.stdout)


def bus_log_rates(path, at_s: float, before_s: float = 3.0, after_s: float = 1.0) -> list[float]:
    """Frames per second in bus.log (candump -L: "(t) can0 ID#DATA", t in
    simulated seconds) over every 1 s window ending between `at_s - before_s`
    and `at_s + after_s`, in 0.1 s steps: the page's reading, taken at about
    `at_s` on the wall clock, falls among them."""
    times = []
    with open(path) as f:
        for line in f:
            if line.startswith("("):
                t = float(line[1 : line.index(")")])
                if at_s - before_s - 1.0 <= t <= at_s + after_s:
                    times.append(t)
    ends = [at_s - before_s + 0.1 * k for k in range(int(round((before_s + after_s) / 0.1)) + 1)]
    return [sum(1 for t in times if end - 1.0 < t <= end) / 1.0 for end in ends]


def test_web_board_list_matches_the_scenario(live):
    lv = live
    wait_for(lambda: [t for t in tiles(lv) if "not-heard" not in t["cls"]], 15, message="a heard board")
    shown = tiles(lv)  # the layout's boards are on the page from the start, heard or not
    assert sorted(t["id"] for t in shown) == lv.board_ids
    wait_for(
        lambda: all("not-heard" not in t["cls"] and len(t["nodes"]) == 4 for t in tiles(lv)),
        10,
        message="every scenario board heard",
    )
    shown = {t["id"]: t for t in tiles(lv)}
    # laid out by position: the row's x order is the column order
    by_x = sorted(lv.board_ids, key=lambda b: lv.positions[b][0])
    assert [int(shown[b]["col"]) for b in by_x] == list(range(1, len(by_x) + 1))
    assert len({shown[b]["row"] for b in by_x}) == 1
    boards = cli_json(lv, "boards", "--wait", "1.5", "--json")
    for bid, t in shown.items():
        assert [n[0] for n in t["nodes"]] == list(NODE_NAMES)
        assert all(n[1] in ("idle", "active") for n in t["nodes"])
        heartbeat = boards[str(bid)]["heartbeat"]
        # every heartbeat counter is on the tile
        assert set(t["counters"]) == set(heartbeat) - {"engine_mode"}
        assert t["counters"]["config_version"] == str(heartbeat["config_version"])
        assert t["counters"]["fault_flags"] == hex(heartbeat["fault_flags"])


def test_web_node_rests_then_wakes_after_the_entry(live):
    lv = live
    By = lv.By
    wait_for(
        lambda: node_mode(lv, 1, 0) == "idle",
        WALK_AT_S - 2 - sim_time(lv),
        message="board 1's Protocell resting before the walker comes",
    )
    lv.seen["idle_before_entry_at"] = sim_time(lv)
    assert sim_time(lv) < WALK_AT_S
    wait_for(lambda: sim_time(lv) >= WALK_AT_S, 30)
    lv.driver.find_element(By.ID, "entry-btn").click()
    charts = js(lv, "return document.querySelectorAll('svg.chart').length")
    assert charts == 16
    assert js(lv, "return document.querySelectorAll('svg.chart line.entry-marker').length") == charts
    wait_for(lambda: node_mode(lv, 1, 0) == "active", 12, message="board 1's Protocell awake after the walker")
    lv.seen["board1_active_at"] = sim_time(lv)
    # the walker goes on along the row: the other Protocells wake too
    wait_for(lambda: all(node_mode(lv, b, 0) == "active" for b in lv.board_ids), 8, message="all Protocells awake")
    lv.seen["bus_fps"] = float(lv.driver.find_element(By.ID, "bus-fps").text)
    lv.seen["bus_load"] = float(lv.driver.find_element(By.ID, "bus-load").text)
    lv.seen["bus_read_at"] = sim_time(lv)
    # the charts carry what the page has heard: action value and mean error lines
    # one action-value line per chart: a polyline, or held dots for a node with few steps yet
    lines = "svg.chart polyline.line-av, svg.chart path.line-av.held"
    assert js(lv, f"return document.querySelectorAll('{lines}').length") == charts
    assert js(lv, f"return document.querySelectorAll('{lines.replace('-av', '-me')}').length") == charts
    stats = js(lv, "return window.cblaStats")
    assert stats["updates"] > 20
    assert max(stats["latencyMs"][-20:]) < 1000  # the page is less than a second behind the bus


def shown_tree(lv) -> dict:
    return js(
        lv,
        """const t = document.getElementById('tree');
        return {dump: t.dataset.dumpId, regions: [...t.querySelectorAll('g.region')].map(g => ({
            id: +g.dataset.regionId, exemplars: +g.dataset.exemplars, leaf: g.classList.contains('leaf'),
            text: [...g.querySelectorAll('text')].map(x => x.textContent),
            // every line inside its box, whole (the text starts 6 px in)
            fits: [...g.querySelectorAll('text')].every(
                x => x.getComputedTextLength() + 6 <= +g.querySelector('rect').getAttribute('width'))}))}""",
    )


def shown_close(shown: str, want: float) -> bool:
    """4 significant digits, whole counts from 1000 on (the page's fmtCounts)."""
    return abs(float(shown) - want) <= max(5e-4 * abs(want), 0.5 if abs(want) >= 1000 else 1e-9)


def assert_tree_shown_equals(shown: dict, dump: dict) -> None:
    assert shown["dump"] == str(dump["dump_id"])
    by_id = {r["id"]: r for r in shown["regions"]}
    assert sorted(by_id) == sorted(r["region_id"] for r in dump["regions"])
    for r in dump["regions"]:
        s = by_id[r["region_id"]]
        assert s["text"][0] == f"region {r['region_id']}"
        assert s["exemplars"] == r["exemplar_count"] and s["text"][1] == f"exemplars {r['exemplar_count']}"
        # error and value with their unit, each on its line
        err = re.fullmatch(r"error (\S+) counts", s["text"][2])
        val = re.fullmatch(r"value (\S+) counts", s["text"][3])
        assert err and val, s["text"]
        assert shown_close(err[1], r["mean_error"]), (err[1], r)
        assert shown_close(val[1], r["action_value"]), (val[1], r)
        assert s["fits"], s["text"]
        assert s["leaf"] == bool(r["is_leaf"])
        if r["is_leaf"]:
            want = "leaf, under-determined" if r["under_determined"] else f"leaf, {len(r['coefficients'])} coefficients"
            assert s["text"][4] == want
        else:
            # the split by its variable's name, as `cbla tree` names it, the cut in its unit
            m = re.fullmatch(r"(\S+) < (\S+)( counts| %|)", s["text"][4])
            assert m, s["text"][4]
            name, cut, unit = m.groups()
            assert name == r["split_variable"] == dump["inputs"][r["split_dim"]]
            assert unit == {"led_duty": " %", "motion": ""}.get(name, " counts"), s["text"][4]
            assert shown_close(cut, r["split_value"])


def test_web_tree_equals_cbla_tree(live):
    lv = live
    lv.driver.find_element(lv.By.CSS_SELECTOR, '.node[data-board="1"][data-node="0"]').click()
    first = wait_for(lambda: (t := shown_tree(lv))["regions"] and t["dump"] and t, 10, message="a tree on the page")
    out = lv.tmp / "tree.json"
    cli(*bus_args(lv.sim_port), "--host-id", OTHER_HOST, "tree", "1", "0", "--json", out, check_rc=EXIT_OK)
    dump = json.loads(out.read_text())
    assert len(dump["regions"]) >= 3, "the Protocell should have split by now"
    # the page shows the newest dump heard on the bus: the one `cbla tree` got
    wait_for(lambda: shown_tree(lv)["dump"] == str(dump["dump_id"]), 5, message="the page showing cbla tree's dump")
    assert_tree_shown_equals(shown_tree(lv), dump)
    # the README's picture: the row awake after the walker, a tree open
    shot = lv.tmp / "web.png"
    lv.driver.save_screenshot(str(shot))
    assert shot.stat().st_size > 20000 and shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    target = os.environ.get("CBLA_WEB_SCREENSHOT")
    if target:
        shutil.copyfile(shot, REPO / target)
    # the dump fetched by the click is an earlier state of the same tree: splits are permanent
    later = {r["region_id"]: r for r in dump["regions"]}
    for r in first["regions"]:
        assert r["id"] in later and (not r["leaf"] or r["id"] in later)
        if not r["leaf"]:
            assert not later[r["id"]]["is_leaf"]


def config_inputs(lv, board: int, node: int) -> dict:
    return js(
        lv,
        f"const t = document.getElementById('config-table');"
        f"if (t.dataset.board !== '{board}' || t.dataset.node !== '{node}') return {{}};"
        "return Object.fromEntries([...t.querySelectorAll('input')].map(i => [i.name, i.value]))",
    )


def set_input(lv, name: str, value: str) -> None:
    box = lv.driver.find_element(lv.By.CSS_SELECTOR, f'#config-table input[name="{name}"]')
    box.clear()
    box.send_keys(value)


def test_web_refused_config_shows_the_boards_reason(live):
    lv = live
    By = lv.By
    lv.driver.find_element(By.CSS_SELECTOR, '.node[data-board="2"][data-node="1"]').click()
    shown = wait_for(lambda: len(v := config_inputs(lv, 2, 1)) == 21 and v, 10, message="21 parameters on the page")
    before = cli_json(lv, "config", "get", "2", "1", "--json")
    for k, v in before["values"].items():
        if isinstance(v, bool):  # booleans as true/false on the page and in the CLI's JSON
            assert shown[k] == ("true" if v else "false"), k
            continue
        assert math.isclose(float(shown[k]), v, rel_tol=5e-4, abs_tol=1e-9), k
    set_input(lv, "split_threshold", "1")
    lv.driver.find_element(By.ID, "config-apply").click()
    result = wait_for(
        lambda: (t := lv.driver.find_element(By.ID, "config-result").text).startswith("refused") and t,
        10,
        message="the refusal on the page",
    )
    p = cli(*bus_args(lv.sim_port), "--host-id", OTHER_HOST, "config", "set", "2", "1", "split_threshold=1")
    assert p.returncode == EXIT_REJECTED
    reason = p.stderr.split("board rejected the request: ", 1)[1].strip()
    assert "split_threshold" in reason
    assert result == f"refused by board 2: {reason}"
    after = cli_json(lv, "config", "get", "2", "1", "--json")
    assert after["values"] == before["values"] and after["config_version"] == before["config_version"]
    # an accepted value from the page reaches the engine
    set_input(lv, "split_threshold", shown["split_threshold"])
    set_input(lv, "ridge", "0.002")
    lv.driver.find_element(By.ID, "config-apply").click()
    wait_for(
        lambda: lv.driver.find_element(By.ID, "config-result").text.startswith("accepted"),
        10,
        message="the accepted change",
    )
    now = cli_json(lv, "config", "get", "2", "1", "--json")
    assert math.isclose(now["values"]["ridge"], 0.002, rel_tol=1e-6)
    assert now["config_version"] != before["config_version"]
    lv.seen["config_after_set"] = now


def http(method: str, url: str, body: dict | None = None, headers: dict | None = None) -> int:
    req = urllib.request.Request(
        url,
        method=method,
        data=None if body is None else json.dumps(body).encode(),
        headers={"Content-Type": "application/json", **(headers or {})},
    )
    try:
        with urllib.request.urlopen(req, timeout=10) as r:
            return r.status
    except urllib.error.HTTPError as e:
        return e.code


def test_web_config_without_the_token_is_rejected_and_changes_nothing(live):
    lv = live
    By = lv.By
    before = cli_json(lv, "config", "get", "2", "1", "--json")
    evil = {"values": {"ridge": 0.5, "epsilon_max": 0.9}}
    assert http("POST", f"{lv.cfg.base}/api/config/2/1", evil) == 401
    assert http("POST", f"{lv.cfg.base}/api/config/2/1", evil, {"X-CBLA-Token": "guess"}) == 401
    assert http("GET", f"{lv.cfg.base}/api/config/2/1") == 401
    # the read-only server refuses configuration even with the other server's token
    assert http("POST", f"{lv.ro.base}/api/config/2/1", evil, {"X-CBLA-Token": lv.cfg.token}) == 403
    assert http("GET", f"{lv.ro.base}/api/config/2/1") == 403
    # and its page says so instead of showing parameters, but still draws the tree
    lv.page_opened_at = sim_time(lv)
    lv.driver.get(lv.ro.base + "/")
    wait_for(lambda: lv.driver.find_element(By.ID, "access").text == "read-only", 10)
    wait_for(lambda: tiles(lv) and all(len(t["nodes"]) == 4 for t in tiles(lv)), 10)
    lv.driver.find_element(By.CSS_SELECTOR, '.node[data-board="2"][data-node="1"]').click()
    wait_for(lambda: shown_tree(lv)["regions"], 10, message="tree on the read-only page")
    assert lv.driver.find_element(By.ID, "config").is_displayed() is False
    assert lv.driver.find_element(By.ID, "config-note").text.startswith("read-only")
    after = cli_json(lv, "config", "get", "2", "1", "--json")
    assert after["values"] == before["values"] and after["config_version"] == before["config_version"]


def test_web_download_is_a_python_can_log_of_what_the_page_saw(live):
    lv = live
    time.sleep(2.0)
    lv.driver.find_element(lv.By.ID, "download").click()
    path = wait_for(lambda: [p for p in lv.downloads.glob("*.log")], 15, message="the downloaded log")[0]
    span = sim_time(lv) - lv.page_opened_at
    p = cli("decode", path, check_rc=EXIT_OK)
    recs = [json.loads(line) for line in p.stdout.splitlines()]
    assert "dropped 0" in p.stderr
    assert {r["source"] for r in recs if r["kind"] == "heartbeat"} == set(lv.board_ids)
    stamps = [r["timestamp"] for r in recs]
    # from the moment the page was opened to the click, not the whole session
    assert 0.5 * span < max(stamps) - min(stamps) < span + 1.5, (span, min(stamps), max(stamps))


def test_web_boards_turn_stale_when_the_bus_falls_silent(live):
    lv = live
    By = lv.By
    assert stop(lv.sim) == 130  # stopped by Ctrl-C: summary still written
    wait_for(lambda: all("stale" in t["cls"].split() for t in tiles(lv)), 8, message="every board stale")
    wait_for(lambda: lv.driver.find_element(By.ID, "bus-lost").is_displayed(), 5, message="the bus-lost banner")
    assert "bus lost" in lv.driver.find_element(By.ID, "bus-lost").text
    summary = json.loads((lv.run / "summary.json").read_text())
    woke = summary["wake_order"][0]["left_idle_at_s"]["1/protocell"]
    assert woke is not None and woke > WALK_AT_S
    # the page showed board 1 awake at most a couple of seconds after the simulator says it woke
    # (the board tells within 1 s: telemetry every 20th step, heartbeat 1 Hz)
    assert woke - 1.0 < lv.seen["board1_active_at"] < woke + 2.5, (woke, lv.seen)
    # frames/s on the page agree with the simulated bus's own log around the
    # moment it was read (the page counts the last second; the rate changes
    # as boards wake, so the run's average is no reference)
    rates = bus_log_rates(lv.run / "bus.log", lv.seen["bus_read_at"])
    assert 0.7 * min(rates) < lv.seen["bus_fps"] < 1.3 * max(rates), (min(rates), max(rates), lv.seen)
    # and the load is those frames' bits: per frame as the simulator charged them over the run
    bits_per_frame_run = summary["bus"]["load_pct"] / (summary["bus"]["frames"] / summary["duration_s"])
    bits_per_frame_page = lv.seen["bus_load"] / lv.seen["bus_fps"]
    assert 0.8 * bits_per_frame_run < bits_per_frame_page < 1.2 * bits_per_frame_run, lv.seen


def test_web_ctrl_c_and_sigterm_stop_the_server_with_a_page_open(live):
    lv = live
    assert lv.driver.current_url.startswith(lv.ro.base)  # this page's event stream is open
    for server, sig in ((lv.ro, signal.SIGINT), (lv.cfg, signal.SIGTERM)):
        t = time.monotonic()
        assert stop(server.proc, sig) == EXIT_OK
        assert time.monotonic() - t < 4.0
