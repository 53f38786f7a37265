"""The repository stands alone: no file cites a document outside it, names a
path of one particular machine, or writes a package mirror into a script."""

import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

# Built from pieces so that this file does not match itself.
OUTSIDE_DOC = re.compile("DESIGN" + r"\.md")
MACHINE_PATH = re.compile(r"(?<![\w.])/(?:" + "work|root|home|Users" + r")/")
URL = re.compile(r"https?://")


def tracked_text_files() -> list[Path]:
    names = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True).stdout
    files = []
    for name in names.decode().split("\0"):
        path = ROOT / name
        if name and path.is_file() and b"\0" not in path.read_bytes()[:4096]:
            files.append(path)
    return files


def hits(pattern: re.Pattern, files: list[Path]) -> list[str]:
    found = []
    for path in files:
        for n, line in enumerate(path.read_text(encoding="utf-8", errors="replace").splitlines(), 1):
            if pattern.search(line):
                found.append(f"{path.relative_to(ROOT)}:{n}: {line.strip()}")
    return found


def test_no_document_outside_the_repository_is_cited():
    assert hits(OUTSIDE_DOC, tracked_text_files()) == []


def test_no_path_of_a_particular_machine():
    assert hits(MACHINE_PATH, tracked_text_files()) == []


def test_setup_scripts_name_no_package_mirror():
    scripts = [ROOT / "tools" / "setup.sh", ROOT / "tools" / "deb_src.sh"]
    assert hits(URL, scripts) == []
