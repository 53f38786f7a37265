"""tools/plot_light_curve.py and tools/plot_virtual_inputs.py never leave
half an image where a whole one was: the PNG is written beside its name and
renamed once whole, and a planted link at the name is refused. The real
tools on the real simulator programs; the crash mid-write is a real one, a
file-size limit (RLIMIT_FSIZE) the PNG outgrows."""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
BUILD = Path(os.environ.get("CBLA_BUILD_DIR", ROOT / "build" / "native"))
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
EXIT_FILE = 7  # the host's exit code for an output it cannot write (cbla.cli.EXIT_FILE)


def short_exp3(path: Path) -> Path:
    """exp3 cut to 6 s with its light switched at 3 s: small run files."""
    sc = json.loads((ROOT / "scenarios" / "exp3.json").read_text())
    sc.update(duration_s=6, light_events=[{"at_s": 3, "room_lux": 200}], tree_snapshot_every_s=0)
    path.write_text(json.dumps(sc))
    return path


TOOLS = {
    "plot_light_curve": (BUILD / "firmware" / "sim" / "tools" / "light_curve", lambda tmp: []),
    "plot_virtual_inputs": (BUILD / "cbla-sim", lambda tmp: ["--scenario", str(short_exp3(tmp / "exp3_short.json"))]),
}


def run_tool(name: str, tmp: Path, out: Path, file_limit: int | None = None):
    program, extra = TOOLS[name]
    if not program.is_file():
        pytest.skip(f"{program} not built (set CBLA_BUILD_DIR)")
    env = dict(os.environ, MPLCONFIGDIR=str(tmp / "mpl"), PYTHONDONTWRITEBYTECODE="1")

    def limit():
        if file_limit is not None:
            # The write past the limit fails (EFBIG; Python ignores SIGXFSZ).
            resource.setrlimit(resource.RLIMIT_FSIZE, (file_limit, file_limit))

    cmd = [sys.executable, str(ROOT / "tools" / f"{name}.py"), "--build-dir", str(BUILD), "--out", str(out)]
    return subprocess.run(
        [*cmd, *extra(tmp)], cwd=ROOT, env=env, capture_output=True, text=True, timeout=300, preexec_fn=limit
    )


def whole_png(path: Path) -> bool:
    data = path.read_bytes()
    return data.startswith(PNG_MAGIC) and data.endswith(b"IEND\xaeB`\x82")


def leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".part"))


@pytest.mark.parametrize("name", list(TOOLS))
def test_a_crash_while_the_png_is_written_leaves_the_previous_image(tmp_path, name):
    out = tmp_path / "figs" / "figure.png"
    first = run_tool(name, tmp_path, out)
    assert first.returncode == 0, first.stderr
    assert whole_png(out)
    good = out.read_bytes()
    # Every other file the tool (and the simulator it runs) writes stays under the limit; the PNG does not.
    p = run_tool(name, tmp_path, out, file_limit=len(good) * 6 // 10)
    assert out.read_bytes() == good, f"the previous image is whole ({out.stat().st_size} of {len(good)} bytes)"
    assert p.returncode == EXIT_FILE, (p.returncode, p.stderr)
    assert "cannot write" in p.stderr and "File too large" in p.stderr and "Traceback" not in p.stderr, p.stderr
    assert leftovers(out.parent) == [], "the temporary file is removed"


@pytest.mark.parametrize("name", list(TOOLS))
@pytest.mark.parametrize("how", ["symlink", "hard link"])
def test_a_planted_link_at_the_output_is_refused(tmp_path, name, how):
    victim = tmp_path / "victim.png"
    victim.write_bytes(b"somebody else's file\n")
    out = tmp_path / "figure.png"
    if how == "symlink":
        out.symlink_to(victim)
    else:
        os.link(victim, out)
    p = run_tool(name, tmp_path, out)
    assert p.returncode == EXIT_FILE, (p.returncode, p.stderr)
    assert ("symbolic link" if how == "symlink" else "hard links") in p.stderr, p.stderr
    assert victim.read_bytes() == b"somebody else's file\n"
    assert out.is_symlink() == (how == "symlink") and leftovers(tmp_path) == []
