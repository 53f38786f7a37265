"""Helpers for the `cbla web` tests (no tests here): a short live scenario,
starting `cbla web`, headless Chromium from Debian driven by Selenium."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

from test_cli_support import REPO, bus_args, free_port, stop, wait_port

CHROMIUM = os.environ.get("CBLA_CHROMIUM") or shutil.which("chromium") or "/usr/bin/chromium"
CHROMEDRIVER = os.environ.get("CBLA_CHROMEDRIVER") or shutil.which("chromedriver") or "/usr/bin/chromedriver"


def short_row_scenario(path: Path, walk_at_s: float, duration_s: float) -> Path:
    """row4 (four clusters, its own engine parameters) with the walk past the
    row moved early, so a test sees the Protocells rest and wake within a minute."""
    sc = json.loads((REPO / "scenarios" / "row4.json").read_text())
    sc["name"] = "row4_early"
    sc["duration_s"] = duration_s
    sc["tree_snapshot_every_s"] = 0
    sc["occupants"] = [{"walk_past": dict(sc["occupants"][0]["walk_past"], start_s=walk_at_s)}]
    path.write_text(json.dumps(sc, indent=1))
    return path


class WebServer:
    """A real `cbla web` subprocess on a loopback port."""

    def __init__(self, sim_port: int, *extra: str):
        self.port = free_port()
        env = dict(os.environ)
        env.pop("CBLA_INTERFACE", None)
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "cbla.cli", *bus_args(sim_port), "web", "--port", str(self.port), *extra],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
        )
        self.token = None
        self.url = None
        end = time.monotonic() + 30
        assert self.proc.stdout is not None and self.proc.stderr is not None  # both PIPE
        while time.monotonic() < end and self.url is None:
            line = self.proc.stdout.readline()
            if not line:
                raise RuntimeError(f"cbla web exited: {self.proc.stderr.read()}")
            if line.startswith("cbla web: access token "):
                self.token = line.split()[-1]
            elif line.startswith("cbla web: open "):
                self.url = line.split()[3]
        wait_port(self.port, self.proc)
        self.base = f"http://127.0.0.1:{self.port}"

    def stop(self) -> int:
        return stop(self.proc)


def chrome(download_dir: Path, width: int = 1900, height: int = 1000):
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    if not (Path(CHROMIUM).exists() and Path(CHROMEDRIVER).exists()):
        raise RuntimeError(
            f"headless Chromium not installed ({CHROMIUM}, {CHROMEDRIVER}): run tools/setup.sh "
            "as root (Debian packages chromium and chromium-driver)"
        )
    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for a in (
        "--headless=new",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-dev-shm-usage",
        f"--window-size={width},{height}",
        "--hide-scrollbars",
    ):
        opts.add_argument(a)  # --no-sandbox: CI runs as root, where Chromium's sandbox cannot start
    opts.add_experimental_option(
        "prefs", {"download.default_directory": str(download_dir), "download.prompt_for_download": False}
    )
    return webdriver.Chrome(service=Service(CHROMEDRIVER), options=opts)


def wait_for(what, timeout: float, interval: float = 0.1, message: str = ""):
    """Polls `what()` until it returns something truthy; that value."""
    end = time.monotonic() + timeout
    while True:
        v = what()
        if v:
            return v
        if time.monotonic() > end:
            raise AssertionError(f"timed out after {timeout} s waiting for {message or what}")
        time.sleep(interval)


# The page is checked at these sizes (CSS px): a desktop window and a phone.
VIEWPORTS = {"desktop": (1280, 800), "phone": (390, 844)}


def set_viewport(driver, viewport: str) -> None:
    """Chromium emulates the named VIEWPORTS size (a phone as a mobile device)
    and the page has re-laid itself out for it."""
    width, height = VIEWPORTS[viewport]
    driver.execute_cdp_cmd(
        "Emulation.setDeviceMetricsOverride",
        {"width": width, "height": height, "deviceScaleFactor": 1, "mobile": viewport == "phone"},
    )
    wait_for(lambda: driver.execute_script("return window.innerWidth") == width, 5, message=f"{width} px wide")
    driver.execute_script("window.dispatchEvent(new Event('resize'))")
