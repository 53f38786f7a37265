"""Instructions per function of the QEMU image (firmware/target), counted
exactly: QEMU logs every translation block it executes (`-d exec,nochain`)
and the instructions of each block when it translates it (`-d in_asm`);
this script multiplies the two per block and sums them by function.

Self counts only: a function's figure is the instructions executed inside
it, so the soft-float helpers (__aeabi_fmul, __addsf3, ...) appear under
their own names; `calls` is how often a function's first block ran (entries,
loops back to the first instruction included).

The image runs three phases (tools/target.sh): the bare cluster, the board
application, the forced worst tick; the figures are given for each (the
phases start at target::run_board and target::run_worst_tick).

  python tools/target_profile.py [--elf build/arm/firmware/target/cbla_qemu.elf] [--top 40]

Build the image first (`make target` or `cmake --build build/arm --target
cbla_qemu`). The log is read as QEMU writes it (a pipe), never stored.
"""

import argparse
import bisect
import re
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_ELF = ROOT / "build" / "arm" / "firmware" / "target" / "cbla_qemu.elf"
TRACE = re.compile(r"^Trace \d+: \S+ \[[0-9a-f]+/([0-9a-f]+)/")
PHASES = ("cluster", "board", "worst tick")
PHASE_ENTRIES = ("run_board", "run_worst_tick")  # functions that start phases 2 and 3


def entry_points(elf: Path) -> dict:
    """{address: demangled name} of the image's functions."""
    out = subprocess.run(["arm-none-eabi-nm", "-C", str(elf)], capture_output=True, text=True, check=True).stdout
    names = {}
    for line in out.splitlines():
        parts = line.split(" ", 2)
        if len(parts) == 3 and parts[1] in "tTwW":
            names[int(parts[0], 16) & ~1] = parts[2]
    return names


def profile(elf: Path, icount_shift: int, timeout_s: int, phases: int = len(PHASES)):
    cmd = [
        "qemu-system-arm", "-M", "mps2-an386", "-nographic", "-monitor", "none",
        "-semihosting-config", "enable=on,target=native",
        "-icount", f"shift={icount_shift},sleep=off", "-kernel", str(elf),
        "-d", "exec,nochain,in_asm", "-D", "/dev/stdout",
    ]  # fmt: skip
    sizes = {}  # block address -> instructions (the latest translation)
    runs = [defaultdict(int) for _ in PHASES]  # per phase: block address -> executions
    names = entry_points(elf)
    starts = {
        a: 1 + PHASE_ENTRIES.index(e) for a, n in names.items() for e in PHASE_ENTRIES if n.split("(")[0].endswith(e)
    }
    phase = 0
    block = None
    with subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True, bufsize=1 << 20) as qemu:
        assert qemu.stdout is not None
        for line in qemu.stdout:
            if line.startswith("Trace"):
                m = TRACE.match(line)
                if m:
                    pc = int(m.group(1), 16)
                    phase = max(phase, starts.get(pc, 0))
                    if phase >= phases:  # the phases asked for are done
                        qemu.kill()
                        break
                    runs[phase][pc] += 1
                block = None
            elif line.startswith("IN:"):
                block = -1  # the next address line starts the block
            elif block is not None and line.startswith("0x"):
                pc = int(line[2:10], 16)
                if block == -1:
                    block = pc
                    sizes[block] = 0
                sizes[block] += 1
            elif line.strip() == "" or line.startswith("-"):
                block = None
        qemu.wait(timeout=timeout_s)
    return names, sizes, runs


def by_function(names: dict, sizes: dict, runs: dict):
    starts = sorted(names)
    instr = defaultdict(int)
    calls = defaultdict(int)
    for pc, n in runs.items():
        i = bisect.bisect_right(starts, pc) - 1
        name = names[starts[i]] if i >= 0 else "?"
        instr[name] += n * sizes.get(pc, 0)
        if pc in names:
            calls[names[pc]] += n
    return instr, calls


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--elf", type=Path, default=DEFAULT_ELF)
    ap.add_argument("--top", type=int, default=40, help="functions listed per phase")
    ap.add_argument("--icount-shift", type=int, default=0)
    ap.add_argument("--timeout", type=int, default=3600, help="seconds QEMU may run")
    ap.add_argument(
        "--phases", type=int, default=len(PHASES), help="profile only the first N phases (1: the bare cluster, minutes)"
    )
    args = ap.parse_args()
    if not args.elf.is_file():
        print(f"target_profile: {args.elf} missing; build it with `make target`", file=sys.stderr)
        return 1
    names, sizes, runs = profile(args.elf, args.icount_shift, args.timeout, args.phases)
    for label, phase in list(zip(PHASES, runs, strict=True))[: args.phases]:
        instr, calls = by_function(names, sizes, phase)
        total = sum(instr.values())
        print(f"# {label}: {total} instructions")
        for name, n in sorted(instr.items(), key=lambda kv: -kv[1])[: args.top]:
            print(f"{n:>12} {100.0 * n / max(total, 1):5.1f} % {calls.get(name, 0):>9} calls  {name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
