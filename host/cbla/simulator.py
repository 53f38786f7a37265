"""Finding the cbla-sim binary, and `cbla sim` (runs it).

The host package does not guess where a build tree is: the binary comes
from an explicit build folder (an option such as `--build-dir`), else
$CBLA_BUILD_DIR, else build/native/ of the current folder (`make build` run in
the repository root makes it: what the README does), else the PATH."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
from pathlib import Path

from cbla.errors import SimulatorNotFound

SIM_NAME = "cbla-sim"
BUILD_DIR_ENV = "CBLA_BUILD_DIR"
DEFAULT_BUILD_DIR = Path("build") / "native"  # relative to the current folder
HOW_TO_POINT = (
    f"run `make build` in the repository root and start from there (build/native/{SIM_NAME}), "
    f"pass --build-dir DIR or set {BUILD_DIR_ENV}=DIR (the CMake build folder), or put {SIM_NAME} on PATH"
)


def find_simulator(build_dir: Path | str | None = None) -> Path:
    """cbla-sim in `build_dir`, else in $CBLA_BUILD_DIR, else in ./build/native, else on PATH.
    CMake puts it at the top of the build folder (RUNTIME_OUTPUT_DIRECTORY)."""
    chosen = build_dir if build_dir is not None else os.environ.get(BUILD_DIR_ENV) or None
    if chosen is not None:
        exe = Path(chosen) / SIM_NAME
        if exe.is_file() and os.access(exe, os.X_OK):
            return exe
        where = "--build-dir" if build_dir is not None else f"${BUILD_DIR_ENV}"
        raise SimulatorNotFound(f"{exe} not built ({where} is {chosen}): build it with `make build`, or {HOW_TO_POINT}")
    here = Path.cwd() / DEFAULT_BUILD_DIR / SIM_NAME
    if here.is_file() and os.access(here, os.X_OK):
        return here
    found = shutil.which(SIM_NAME)
    if found is None:
        raise SimulatorNotFound(f"{SIM_NAME} not found: {HOW_TO_POINT}")
    return Path(found)


def run_sim(args: list[str], build_dir: Path | None = None) -> int:
    """Runs cbla-sim with `args`; its exit status is the command's.

    Ctrl-C and SIGTERM are passed on to cbla-sim, which stops, writes every
    file and exits with 130; this waits for that instead of killing it (what
    subprocess does on KeyboardInterrupt)."""
    exe = find_simulator(build_dir)
    proc: subprocess.Popen | None = None
    received: list[int] = []

    def pass_on(signum, _frame):
        received.append(signum)
        if proc is not None:
            proc.send_signal(signum)

    previous = {s: signal.signal(s, pass_on) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        proc = subprocess.Popen([str(exe), *args])
        if received:  # arrived before cbla-sim was started
            proc.send_signal(received[0])
        status = proc.wait()
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    return status
