"""`cbla web`'s node panel on a desktop (1280x800) and a phone (390x844):
headless Chromium (Selenium) on the real `cbla web --allow-config` on the
real simulator (`cbla-sim --realtime --socketcand`), a row of four clusters
whose Protocells split fast (a low split threshold), so a wide region tree
(15 regions, 8 leaves side by side) is on the bus within seconds.

- every engine parameter's input has its unit beside it, the unit the host's
  parameter table gives (cbla.params.UNITS, from proto/cbla.proto);
- the region tree fits its panel: no box reaches outside the panel or the
  tree's own area, and nothing is hidden sideways.

CBLA_WEB_PANEL_SHOTS=DIR saves a screenshot of each (tree_desktop.png, ...)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
from test_cli_support import REPO, sim_binary, simulator
from web_support import VIEWPORTS, WebServer, chrome, set_viewport, wait_for

from cbla.params import UNITS

pytestmark = pytest.mark.skipif(
    not sim_binary().exists(), reason=f"cbla-sim not built at {sim_binary()} (set CBLA_BUILD_DIR)"
)

WIDE_BOARD = 1  # its Protocell has 15 regions after about 5 s (cbla-sim, this scenario)
MIN_REGIONS = 12


def fast_split_scenario(path: Path) -> Path:
    sc = json.loads((REPO / "scenarios" / "row4.json").read_text())
    sc["name"] = "row4_fast_split"
    sc["duration_s"] = 600
    sc["tree_snapshot_every_s"] = 0
    sc["params"] = {"protocell": {"split_threshold": 10, "split_threshold_growth": 1.0, "split_lock_steps": 0}}
    path.write_text(json.dumps(sc, indent=1))
    return path


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("panel")
    scenario = fast_split_scenario(tmp / "row4_fast_split.json")
    driver = web = None
    with simulator(tmp / "run", str(scenario), duration=None) as (sim_port, _sim):
        try:
            web = WebServer(sim_port, "--allow-config", "--layout", str(scenario))
            driver = chrome(tmp)
            driver.get(web.url)  # with the token: configuration allowed
            wait_for(
                lambda: driver.execute_script("return document.querySelectorAll('.node').length") == 16,
                20,
                message="every node on the page",
            )
            yield driver
        finally:
            if driver is not None:
                driver.quit()
            if web is not None:
                web.stop()


def open_node(driver, board: int, node: int) -> None:
    """The panel closed (on a phone it covers the boards), then the node clicked."""
    if driver.find_element("id", "panel").is_displayed():
        driver.find_element("id", "panel-close").click()
    driver.find_element("css selector", f'.node[data-board="{board}"][data-node="{node}"]').click()


def shoot(driver, name: str) -> None:
    folder = os.environ.get("CBLA_WEB_PANEL_SHOTS")
    if folder:
        Path(folder).mkdir(parents=True, exist_ok=True)
        driver.save_screenshot(str(Path(folder) / f"{name}.png"))


CONFIG_ROWS = """
const panel = document.getElementById('panel').getBoundingClientRect();
const rows = [];
for (const tr of document.querySelectorAll('#config-table tr')) {
  const input = tr.querySelector('input');
  const unit = tr.querySelector('td.unit');
  const i = input.getBoundingClientRect();
  const u = unit ? unit.getBoundingClientRect() : null;
  rows.push({name: input.name, unit: unit ? unit.textContent : null,
    fontPx: unit ? parseFloat(getComputedStyle(unit).fontSize) : 0,
    input: [i.left, i.right, i.top, i.bottom], box: u ? [u.left, u.right, u.top, u.bottom] : null,
    cut: [...tr.cells].filter(c => c.scrollWidth > c.clientWidth + 1).map(c => c.textContent || c.firstChild?.name)});
}
const d = document.documentElement;
return {rows, panel: [panel.left, panel.right], sideways: d.scrollWidth > d.clientWidth};
"""


@pytest.mark.parametrize("viewport", list(VIEWPORTS))
def test_every_parameter_input_shows_its_unit(page, viewport):
    driver = page
    set_viewport(driver, viewport)
    open_node(driver, 2, 1)
    wait_for(
        lambda: driver.execute_script("return document.querySelectorAll('#config-table input').length") == len(UNITS),
        15,
        message="the node's parameters on the page",
    )
    shoot(driver, f"units_{viewport}")
    got = driver.execute_script(CONFIG_ROWS)
    assert not got["sideways"], "the page scrolls sideways"
    left, right = got["panel"]
    assert [r["name"] for r in got["rows"]] == list(UNITS)
    for r in got["rows"]:
        assert r["unit"] == UNITS[r["name"]], r
        ul, ur, ut, ub = r["box"]
        il, ir, it, ib = r["input"]
        assert ul >= ir - 0.5 and left - 0.5 <= ul and ur <= right + 0.5, f"{r['name']}: the unit beside its input: {r}"
        assert it <= (ut + ub) / 2 <= ib, f"{r['name']}: the unit on its input's line: {r}"
        assert r["fontPx"] >= 11, r
        assert not r["cut"], r


TREE_BOXES = """
const panel = document.getElementById('panel').getBoundingClientRect();
const wrap = document.getElementById('tree-wrap');
const w = wrap.getBoundingClientRect();
const inner = [w.left + wrap.clientLeft, w.left + wrap.clientLeft + wrap.clientWidth];
const boxes = [...document.querySelectorAll('#tree g.region')].map(g => {
  const b = g.querySelector('rect').getBoundingClientRect();
  return {id: +g.dataset.regionId, left: b.left, right: b.right};
});
const d = document.documentElement;
return {panel: [panel.left, panel.right], inner, boxes, hidden: wrap.scrollWidth - wrap.clientWidth,
        layout: document.getElementById('tree').dataset.layout, sideways: d.scrollWidth > d.clientWidth};
"""


def wide_tree_shown(driver) -> bool:
    n = driver.execute_script("return document.querySelectorAll('#tree g.region').length")
    if n >= MIN_REGIONS:
        return True
    driver.find_element("id", "panel-refresh").click()  # the tree is still growing: ask again
    return False


@pytest.mark.parametrize("viewport", list(VIEWPORTS))
def test_a_wide_region_tree_fits_its_panel(page, viewport):
    driver = page
    set_viewport(driver, viewport)
    open_node(driver, WIDE_BOARD, 0)
    wait_for(lambda: wide_tree_shown(driver), 30, interval=1.0, message=f"a tree of {MIN_REGIONS}+ regions")
    shoot(driver, f"tree_{viewport}")
    got = driver.execute_script(TREE_BOXES)
    (p_left, p_right), (i_left, i_right) = got["panel"], got["inner"]
    cut = [b for b in got["boxes"] if b["left"] < max(p_left, i_left) - 0.5 or b["right"] > min(p_right, i_right) + 0.5]
    assert not cut, f"boxes cut at the panel's edges ({got['layout']} layout, panel {got['panel']}): {cut}"
    assert got["hidden"] <= 1, f"{got['hidden']} px of the tree hidden sideways in its panel"
    assert not got["sideways"], "the page scrolls sideways"
