"""`cbla web`'s numbers read whole, with their units, on a desktop (1280x800)
and a phone (390x844): headless Chromium (Selenium) on the real `cbla web
--replay` of a recording whose telemetry carries the longest realistic
values (errors above 10^5 counts happened in exp2 runs, docs/engine.md;
action values are rewards, negative and as small as 10^-4), and heartbeats
of a board up for a week. Nothing on a board's card may be cut: every
element's content fits its box and the card, the page never scrolls
sideways, and every chart range says its unit.

CBLA_WEB_NUMBERS_SHOTS=DIR saves the two screenshots (desktop.png, phone.png)."""

from __future__ import annotations

import math
import os
import re
import subprocess
import sys
from pathlib import Path

import can
import pytest
from test_cli_support import free_port, stop, wait_port
from web_support import CHROMEDRIVER, CHROMIUM, VIEWPORTS, chrome, set_viewport, wait_for

from cbla.bus import message_frames, pb

pytestmark = pytest.mark.skipif(
    not (Path(CHROMIUM).exists() and Path(CHROMEDRIVER).exists()), reason="headless Chromium not installed"
)

BOARDS = (1, 2)
RECORDING_S = 16.0
# (action value, mean error) in turn; each node ends on a different pair, so
# every kind of long number is on a card at the end, and every chart's range
# spans the extremes.
PAIRS = ((-0.000123456, 0.000123456), (31.4159, 8.1234), (-123456.7, 123456.7))
LONGEST_COUNTER = {"uptime_s": 604800, "max_step_time_us": 774280, "ir_shares_missed": 123456, "step_overruns": 65535}
NUMBER = r"(-?[0-9.]+(?:e[+-]\d+)?)"


def write_recording(path: Path) -> dict[tuple[int, int], tuple[float, float]]:
    """A python-can .log of two boards: heartbeats at 1 Hz, every node's
    StepTelemetry at 2 Hz. Returns each node's last (action value, mean error)."""
    last: dict[tuple[int, int], tuple[float, float]] = {}
    transfer = dict.fromkeys([(k, b) for k in ("hb", "st") for b in BOARDS], 0)
    with open(path, "w") as f:
        w = can.io.CanutilsLogWriter(f, channel="can0")

        def put(t: float, msg, board: int, key: str) -> None:
            for fr in message_frames(msg, board, transfer_id=transfer[(key, board)] % 32):
                w.on_message_received(fr.to_can(timestamp=t))
            transfer[(key, board)] += 1

        step = 0
        for tick in range(int(RECORDING_S * 2)):
            t = 1.0 + tick * 0.5
            for b in BOARDS:
                if tick % 2 == 0:
                    put(
                        t,
                        pb.Heartbeat(
                            uptime_s=LONGEST_COUNTER["uptime_s"] + tick // 2,
                            engine_mode=[2, 2, 2, 2],
                            config_version=3,
                            max_step_time_us=LONGEST_COUNTER["max_step_time_us"],
                            ir_shares_missed=LONGEST_COUNTER["ir_shares_missed"],
                            step_overruns=LONGEST_COUNTER["step_overruns"],
                        ),
                        b,
                        "hb",
                    )
                for node in range(4):
                    value, error = PAIRS[(tick + node) % len(PAIRS)]
                    m = [100.0] if node == 0 else [3.0]  # LED 100 %, centre: the longest actions
                    put(
                        t + 0.01 * node,
                        pb.StepTelemetry(
                            node=node,
                            step=step,
                            t_ms=int(t * 1000),
                            m=m,
                            action_value=value,
                            mean_error=error,
                            region=12,
                            region_count=31,
                        ),
                        b,
                        "st",
                    )
                    last[(b, node)] = (value, error)
            step += 1
        w.stop()
    return last


# Every element of a card whose content is wider than its box, or that
# reaches outside the card; and whether the page scrolls sideways.
OVERFLOWS = """
const bad = [];
for (const card of document.querySelectorAll('.board')) {
  const c = card.getBoundingClientRect();
  for (const e of [card, ...card.querySelectorAll('*')]) {
    if (e instanceof SVGElement) continue;
    const r = e.getBoundingClientRect();
    const what = `${card.dataset.board} ${e.className} "${e.textContent.slice(0, 60)}"`;
    if (e.clientWidth > 0 && e.scrollWidth > e.clientWidth) bad.push(`cut: ${what} ${e.scrollWidth}>${e.clientWidth}`);
    if (r.width > 0 && (r.right > c.right + 0.5 || r.left < c.left - 0.5)) bad.push(`outside the card: ${what}`);
  }
}
const d = document.documentElement;
if (d.scrollWidth > d.clientWidth) bad.push(`the page scrolls sideways: ${d.scrollWidth}>${d.clientWidth}`);
return bad;
"""


def card_numbers(driver) -> dict:
    return driver.execute_script(
        """const out = {};
        for (const n of document.querySelectorAll('.node')) out[`${n.dataset.board}/${n.dataset.node}`] = {
          value: n.querySelector('.num-av').textContent, error: n.querySelector('.num-me').textContent,
          action: n.querySelector('.num-m').textContent, scale: n.querySelector('.chart-scale').textContent};
        return out;"""
    )


def close(shown: str, want: float) -> bool:
    return math.isclose(float(shown), want, rel_tol=5e-3)  # 3 significant digits at least


@pytest.fixture(scope="module")
def replayed(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("numbers")
    rec = tmp / "long_numbers.log"
    last = write_recording(rec)
    port = free_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "cbla.cli", "web", "--replay", str(rec), "--speed", "4", "--port", str(port)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    driver = None
    try:
        wait_port(port, proc)
        driver = chrome(tmp, *VIEWPORTS["desktop"])
        driver.get(f"http://127.0.0.1:{port}/")
        wait_for(lambda: driver.find_element("id", "conn").get_attribute("data-state") == "ended", 30, message="end")
        wait_for(lambda: len(card_numbers(driver)) == 4 * len(BOARDS), 5, message="every node on the page")
        yield driver, last
    finally:
        if driver is not None:
            driver.quit()
        stop(proc)


@pytest.mark.parametrize("viewport", list(VIEWPORTS))
def test_every_number_on_a_card_is_whole_with_its_unit(replayed, viewport):
    driver, last = replayed
    set_viewport(driver, viewport)
    shots = os.environ.get("CBLA_WEB_NUMBERS_SHOTS")
    if shots:
        Path(shots).mkdir(parents=True, exist_ok=True)
        driver.save_screenshot(str(Path(shots) / f"{viewport}.png"))
    bad = driver.execute_script(OVERFLOWS)
    assert not bad, "\n".join(bad)
    shown = card_numbers(driver)
    lo_v, hi_v = min(p[0] for p in PAIRS), max(p[0] for p in PAIRS)
    lo_e, hi_e = min(p[1] for p in PAIRS), max(p[1] for p in PAIRS)
    for (board, node), (value, error) in last.items():
        s = shown[f"{board}/{node}"]
        assert s["action"] == ("LED 100 %" if node == 0 else "centre")
        v = re.fullmatch(rf"value {NUMBER} counts", s["value"])
        e = re.fullmatch(rf"error {NUMBER} counts", s["error"])
        assert v and close(v[1], value), s
        assert e and close(e[1], error), s
        # the chart's range labels: each line's min…max over the window, with the unit
        m = re.fullmatch(rf"value {NUMBER}…{NUMBER} counts · error {NUMBER}…{NUMBER} counts · last (\d+) s", s["scale"])
        assert m, s["scale"]
        assert close(m[1], lo_v) and close(m[2], hi_v) and close(m[3], lo_e) and close(m[4], hi_e), s["scale"]
