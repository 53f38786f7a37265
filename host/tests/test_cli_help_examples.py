"""Every example in `cbla --help` and its commands' --help runs as written
(against the real simulator, from a folder laid out like the repository root).

An example is a help line `$ COMMAND`; the lines of one help text run in
order, a trailing `&` in the background (the simulator). The test only
changes what must change on a shared machine: the socketcand port 29536 becomes
a free one, and `cbla web` gets a free --port."""

from __future__ import annotations

import argparse
import os
import re
import shlex
import signal
import subprocess
import sys
import time
import urllib.request

import pytest
from test_cli_support import REPO, free_port, stop, wait_port

from cbla.cli import build_parser

EXAMPLE_PORT = "29536"


def help_texts() -> dict[str, str]:
    """Every parser's help, by its command line."""
    out: dict[str, str] = {}

    def walk(p: argparse.ArgumentParser, name: str) -> None:
        out[name] = p.format_help()
        for action in p._actions:
            if isinstance(action, argparse._SubParsersAction):
                for sub, sp in action.choices.items():
                    walk(sp, f"{name} {sub}")

    walk(build_parser(), "cbla")
    return out


def examples(text: str) -> list[str]:
    return [m.group(1).strip() for m in re.finditer(r"^\s*\$ (.+)$", text, re.MULTILINE)]


EXAMPLES = {name: ex for name, text in help_texts().items() if (ex := examples(text))}


def test_the_main_commands_have_examples():
    for name in ("cbla", "cbla log", "cbla web", "cbla commission", "cbla sim"):
        assert name in EXAMPLES, f"{name} --help has no example"


@pytest.mark.parametrize("name", sorted(EXAMPLES))
def test_help_example_runs(name, tmp_path):
    (tmp_path / "scenarios").symlink_to(REPO / "scenarios")
    port = str(free_port())
    env = dict(os.environ, COLUMNS="120")
    background: list[subprocess.Popen] = []
    try:
        for line in EXAMPLES[name]:
            line = line.replace(EXAMPLE_PORT, port)
            bg = line.endswith("&")
            words = shlex.split(line.rstrip("&").strip())
            assert words[0] == "cbla", f"{name}: an example is a cbla command: {line}"
            cmd = [sys.executable, "-m", "cbla.cli", *words[1:]]
            if "web" in words:
                web_port = free_port()
                cmd += ["--port", str(web_port)]
            proc = subprocess.Popen(
                cmd, cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
            )
            if bg:
                background.append(proc)
                if "--socketcand" in words:
                    wait_port(int(port), proc)
                continue
            if "web" in words:
                # A server: it must serve its page, then stop cleanly on Ctrl-C.
                deadline = time.monotonic() + 20
                while True:
                    assert proc.poll() is None, f"{name}: {line} exited: {proc.stderr.read() if proc.stderr else ''}"
                    try:
                        with urllib.request.urlopen(f"http://127.0.0.1:{web_port}/", timeout=2) as r:
                            assert r.status == 200
                            break
                    except OSError:
                        assert time.monotonic() < deadline, f"{name}: {line} serves nothing"
                        time.sleep(0.3)
                stop(proc, signal.SIGINT)
                continue
            try:
                out, err = proc.communicate(timeout=120)
            except subprocess.TimeoutExpired:
                proc.kill()
                raise
            assert proc.returncode == 0, f"{name}: `{line}` exited {proc.returncode}\n{out}\n{err}"
    finally:
        for p in background:
            stop(p, signal.SIGINT)
