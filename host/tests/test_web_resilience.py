"""`cbla web` in a real browser (headless Chromium, Selenium) against the real
simulator: the page survives the simulator's endpoint going and coming back,
plays a recording with --replay, and works on a phone with the panel open."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest
from test_cli_support import REPO, free_port, sim_binary, stop, wait_port
from web_support import WebServer, chrome, short_row_scenario, wait_for

pytestmark = pytest.mark.skipif(not sim_binary().exists(), reason="cbla-sim not built")
SCREENSHOT = REPO / "docs" / "images" / "web_phone.png"


def start_sim(scenario: Path, out: Path, port: int) -> subprocess.Popen:
    cmd = [str(sim_binary()), str(scenario), "--out", str(out), "--realtime", "--quiet"]
    proc = subprocess.Popen(
        [*cmd, "--socketcand", f"127.0.0.1:{port}"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    wait_port(port, proc)
    return proc


def pill(driver):
    e = driver.find_element("id", "conn")
    return e.get_attribute("data-state"), e.text


def banner(driver):
    e = driver.find_element("id", "bus-lost")
    return e.is_displayed(), e.text


def uptime_of(driver, board: int):
    cells = driver.find_elements("css selector", f'.board[data-board="{board}"] td.v[data-key="uptime_s"]')
    return int(cells[0].text) if cells and cells[0].text.isdigit() else None


def test_the_page_reconnects_when_the_endpoint_restarts(tmp_path):
    scenario = short_row_scenario(tmp_path / "row.json", 300, 600)
    port = free_port()
    sim = start_sim(scenario, tmp_path / "run", port)
    web = WebServer(port, "--layout", str(scenario))
    driver = chrome(tmp_path)
    try:
        driver.get(web.url)
        wait_for(lambda: pill(driver) == ("live", "live") and uptime_of(driver, 1), 20, message="live page")
        assert not banner(driver)[0]
        assert stop(sim) == 130
        # Pill and banner agree: the bus is lost and the page says it is trying again.
        wait_for(lambda: pill(driver)[0] == "down", 10, message="pill shows the loss")
        shown, text = banner(driver)
        assert shown and "bus lost" in text and "reconnecting" in text, text
        assert pill(driver)[1] == "bus lost"
        time.sleep(3.0)  # a few failed tries: the back-off grows
        assert pill(driver)[0] == "down" and banner(driver)[0]
        # The endpoint comes back on the same port: the page is live again, with the restarted boards.
        sim = start_sim(scenario, tmp_path / "run2", port)
        wait_for(lambda: pill(driver) == ("live", "live"), 15, message="pill live again")
        assert not banner(driver)[0], banner(driver)
        wait_for(lambda: (uptime_of(driver, 1) or 99) < 10, 10, message="board 1 heard again after its restart")
        state = json.loads(driver.execute_script("return JSON.stringify(window.cblaStats)"))
        assert state["updates"] > 0
        info = json.loads(
            subprocess.run(["curl", "-s", f"{web.base}/api/state"], capture_output=True, text=True).stdout
        )
        assert info["bus"]["reconnects"] == 1 and info["bus"]["state"] == "live"
    finally:
        driver.quit()
        web.stop()
        stop(sim)


def test_replay_plays_a_recording_into_the_page(tmp_path):
    # A recording: the bus.log of a short simulator run (python-can .log), 4 boards.
    scenario = short_row_scenario(tmp_path / "row.json", 300, 12)
    run = tmp_path / "run"
    subprocess.run([str(sim_binary()), str(scenario), "--out", str(run), "--quiet"], check=True, timeout=60)
    port = free_port()
    env = dict(os.environ)
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "cbla.cli",
            "web",
            "--replay",
            str(run / "bus.log"),
            "--speed",
            "4",
            "--port",
            str(port),
            "--layout",
            str(scenario),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    driver = chrome(tmp_path)
    try:
        wait_port(port, proc)
        driver.get(f"http://127.0.0.1:{port}/")
        wait_for(lambda: pill(driver) == ("live", "replay"), 15, message="replay pill")
        heard = ".board:not(.not-heard)"
        wait_for(lambda: len(driver.find_elements("css selector", heard)) == 4, 15, message="the 4 boards")
        # 12 s of recording at 4x: over in about 3 s, and the page says so.
        wait_for(lambda: pill(driver) == ("ended", "replay ended"), 20, message="replay ended")
        shown, text = banner(driver)
        assert shown and "end of the recording" in text, text
        # Asking a replayed board for anything is refused: there is no bus.
        with pytest.raises(urllib.error.HTTPError) as refused:
            urllib.request.urlopen(f"http://127.0.0.1:{port}/api/tree/1/0", timeout=5)
        assert refused.value.code == 400
    finally:
        driver.quit()
        stop(proc)


def test_phone_layout_with_the_panel_open(tmp_path):
    scenario = short_row_scenario(tmp_path / "row.json", 300, 600)
    port = free_port()
    sim = start_sim(scenario, tmp_path / "run", port)
    web = WebServer(port, "--layout", str(scenario), "--allow-config")
    driver = chrome(tmp_path, width=400, height=800)
    try:
        driver.get(web.url)
        node = '.node[data-board="1"][data-node="1"]'
        wait_for(lambda: driver.find_elements("css selector", node), 20, message="tentacle1 of board 1")
        time.sleep(1.0)
        driver.find_element("css selector", '.node[data-board="1"][data-node="1"]').click()
        panel = driver.find_element("id", "panel")
        wait_for(lambda: panel.is_displayed(), 5, message="panel open")
        wait_for(lambda: "tentacle1" in driver.find_element("id", "panel-title").text, 5, message="panel title")
        time.sleep(2.0)  # tree and read-only note
        geometry = driver.execute_script(
            """
            const p = document.getElementById('panel').getBoundingClientRect();
            const scrollers = [...document.querySelectorAll('*')].filter((e) => {
              const s = getComputedStyle(e);
              return /(auto|scroll)/.test(s.overflowY) && e.scrollHeight > e.clientHeight + 1;
            }).map((e) => e.id || e.className);
            return {left: p.left, right: p.right, top: p.top, width: innerWidth, height: innerHeight,
                    docScroll: document.scrollingElement.scrollHeight > innerHeight + 1 &&
                               getComputedStyle(document.body).overflowY !== 'hidden',
                    scrollers};
            """
        )
        # The panel is the whole screen, and the only thing that scrolls vertically.
        assert geometry["left"] == 0 and geometry["right"] == geometry["width"] and geometry["top"] == 0, geometry
        assert not geometry["docScroll"], geometry
        assert set(geometry["scrollers"]) <= {"panel"}, geometry
        SCREENSHOT.parent.mkdir(parents=True, exist_ok=True)
        driver.save_screenshot(str(tmp_path / "phone.png"))
        if os.environ.get("CBLA_WEB_SCREENSHOT_PHONE"):
            driver.save_screenshot(str(SCREENSHOT))
        driver.find_element("id", "panel-close").click()
        assert not panel.is_displayed()
    finally:
        driver.quit()
        web.stop()
        stop(sim)
