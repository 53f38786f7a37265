"""tools/deb_src.sh: the deb-src entries tools/setup.sh adds come from the
machine's own apt sources, in both formats, and apt itself reads them as
source entries of exactly those archives."""

import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "tools" / "deb_src.sh"

ONE_LINE = """\
# a comment line
deb http://one.example/debian bookworm main contrib   # trailing comment
deb [signed-by=/usr/share/keyrings/one.gpg arch=amd64] http://two.example/debian bookworm-updates main
deb http://three.example/debian bookworm main
deb-src http://three.example/debian bookworm main
"""

DEB822 = """\
Types: deb
# http://snapshot.example/archive/20250520T000000Z
URIs: http://four.example/debian
Suites: bookworm bookworm-updates
Components: main
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg

Types: deb
URIs: http://five.example/debian-security
Suites: bookworm-security
Components: main
Enabled: no

Types: deb deb-src
URIs: http://six.example/debian
Suites: bookworm
Components: main

Types: deb
URIs: http://seven.example/debian
Suites: trixie
Components: main
Signed-By:
 -----BEGIN PGP PUBLIC KEY BLOCK-----
 .
 mQINBGPL0BUBEADmW5NdOOHwPIJlgPu6JDcKw/NZJPR8lsD9K7UgrF6nP3zW1kZG
 -----END PGP PUBLIC KEY BLOCK-----
"""


def run(apt_dir: Path, out_dir: Path) -> subprocess.CompletedProcess:
    out_dir.mkdir(parents=True, exist_ok=True)
    return subprocess.run(
        ["bash", str(SCRIPT), str(apt_dir), str(out_dir)], capture_output=True, text=True, check=False
    )


def apt_uris(parts: Path, tmp: Path) -> list[str]:
    """The index files `apt-get update` would fetch for the entries in `parts` (nothing is fetched)."""
    lists = tmp / "lists"
    (lists / "partial").mkdir(parents=True, exist_ok=True)
    done = subprocess.run(
        [
            "apt-get",
            "-o",
            "Dir::Etc::SourceList=/dev/null",
            "-o",
            f"Dir::Etc::SourceParts={parts}",
            "-o",
            f"Dir::State::Lists={lists}",
            "update",
            "--print-uris",
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    return [line.split("'")[1] for line in done.stdout.splitlines() if line.startswith("'")]


def make_apt_dir(tmp: Path) -> Path:
    apt = tmp / "apt"
    (apt / "sources.list.d").mkdir(parents=True)
    (apt / "sources.list").write_text(ONE_LINE, encoding="utf-8")
    (apt / "sources.list.d" / "debian.sources").write_text(DEB822, encoding="utf-8")
    # Not read by apt (wrong suffix), so not copied either.
    (apt / "sources.list.d" / "other.list.disabled").write_text("deb http://eight.example/x y main\n")
    # A previous run's output is not an input.
    (apt / "sources.list.d" / "cbla-src.sources").write_text(
        "Types: deb-src\nURIs: http://stale.example/debian\nSuites: bookworm\nComponents: main\n"
    )
    return apt


def test_copies_each_enabled_deb_entry_as_deb_src(tmp_path):
    out = tmp_path / "out"
    done = run(make_apt_dir(tmp_path), out)
    assert done.returncode == 0, done.stderr
    assert (out / "cbla-src.list").read_text(encoding="utf-8").splitlines() == [
        "deb-src http://one.example/debian bookworm main contrib",
        "deb-src [signed-by=/usr/share/keyrings/one.gpg arch=amd64] http://two.example/debian bookworm-updates main",
    ]
    stanzas = (out / "cbla-src.sources").read_text(encoding="utf-8").split("\n\n")
    assert len(stanzas) == 2
    assert stanzas[0].splitlines() == [
        "Types: deb-src",
        "URIs: http://four.example/debian",
        "Suites: bookworm bookworm-updates",
        "Components: main",
        "Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg",
    ]
    assert stanzas[1].startswith("Types: deb-src\nURIs: http://seven.example/debian\n")
    assert " -----END PGP PUBLIC KEY BLOCK-----" in stanzas[1]


def test_apt_reads_the_output_as_source_entries_of_those_archives(tmp_path):
    out = tmp_path / "out"
    assert run(make_apt_dir(tmp_path), out).returncode == 0
    (out / "cbla-src.sources").write_text(  # the inline key is a dummy: keep apt to the file paths
        (out / "cbla-src.sources").read_text(encoding="utf-8").split("\n\n")[0] + "\n", encoding="utf-8"
    )
    indexes = sorted(u for u in apt_uris(out, tmp_path) if not u.endswith("InRelease"))
    assert indexes == [
        "http://four.example/debian/dists/bookworm-updates/main/source/Sources.xz",
        "http://four.example/debian/dists/bookworm/main/source/Sources.xz",
        "http://one.example/debian/dists/bookworm/contrib/source/Sources.xz",
        "http://one.example/debian/dists/bookworm/main/source/Sources.xz",
        "http://two.example/debian/dists/bookworm-updates/main/source/Sources.xz",
    ]


def test_no_deb_entry_is_an_error_and_writes_nothing(tmp_path):
    apt = tmp_path / "apt"
    (apt / "sources.list.d").mkdir(parents=True)
    (apt / "sources.list").write_text("# nothing\ndeb-src http://one.example/debian bookworm main\n")
    out = tmp_path / "out"
    done = run(apt, out)
    assert done.returncode == 1
    assert "no deb entry" in done.stderr
    assert list(out.iterdir()) == []
