"""Installs, into a project-local PlatformIO core and libdeps folder, what
`pio test -e native` would otherwise download from the PlatformIO registry,
made from packages of reachable registries:

  platforms/native        tools/pio/platform-native (written here)
  packages/tool-scons     PyPI's scons, already in PlatformIO's Python
  <libdeps>/googletest    Debian's googletest sources (/usr/src/googletest)
  <libdeps>/Nanopb        nanopb's sources (Debian's source package)
  <libdeps>/ArduinoEigen  Debian's Eigen headers (libeigen3-dev) in
                          ArduinoEigen's layout (tools/pio/arduinoeigen)
  <libdeps>/ArxTypeTraits ArduinoEigen's dependency, which no reachable
                          registry has: a stand-in written here
                          (tools/pio/arxtypetraits) that nothing compiles

The teensy31 env cannot be supplied: the Teensy platform, its GCC and the
Teensyduino framework come only from the PlatformIO registry (tools/pio.sh
says so instead of letting PlatformIO try to download them).

PlatformIO treats a folder as an installed package when it holds a manifest
(platform.json, package.json or library.json) and a `.piopm` record naming
the owner, name and version it was installed for; with those in place it
never asks the registry. Run by tools/pio.sh, which points PlatformIO at
these folders; a user with internet runs plain `pio` and gets the registry's
packages instead.

  python supply.py CORE_DIR LIBDEPS_ENV_DIR --nanopb DIR --googletest DIR --eigen DIR
"""

import argparse
import json
import shutil
import sys
from pathlib import Path

import SCons
from platformio.dependencies import get_core_dependencies
from semantic_version import SimpleSpec, Version

HERE = Path(__file__).resolve().parent


def scons_package_version(scons_version: str) -> str:
    """PlatformIO's tool-scons numbering: SCons 4.11.1 is 4.41101.0."""
    major, minor, patch = (int(x) for x in scons_version.split(".")[:3])
    return f"{major}.{40000 + minor * 100 + patch}.0"


def record(folder: Path, pkg_type: str, owner: str, name: str, version: str) -> None:
    """Writes the `.piopm` record PlatformIO's package manager reads back."""
    meta = {
        "type": pkg_type,
        "name": name,
        "version": version,
        "spec": {"owner": owner, "id": None, "name": name, "requirements": None, "uri": None},
    }
    (folder / ".piopm").write_text(json.dumps(meta) + "\n", encoding="utf-8")


def copy_tree(src: Path, dst: Path) -> None:
    if dst.exists():
        shutil.rmtree(dst)
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns("__pycache__", ".piopm"))


def supply_platform(core: Path) -> None:
    dst = core / "platforms" / "native"
    copy_tree(HERE / "platform-native", dst)
    version = json.loads((dst / "platform.json").read_text(encoding="utf-8"))["version"]
    record(dst, "platform", "platformio", "native", version)


def supply_scons(core: Path) -> None:
    version = scons_package_version(SCons.__version__)
    wanted = get_core_dependencies()["tool-scons"]
    if Version(version) not in SimpleSpec(wanted):
        sys.exit(
            f"pio supply: PlatformIO wants tool-scons {wanted}; the installed SCons "
            f"{SCons.__version__} is {version} (fix the pins in tools/setup.sh)"
        )
    dst = core / "packages" / "tool-scons"
    copy_tree(HERE / "tool-scons", dst)
    manifest = {
        "name": "tool-scons",
        "version": version,
        "description": f"SCons {SCons.__version__} from PyPI (installed beside PlatformIO)",
    }
    (dst / "package.json").write_text(json.dumps(manifest, indent=2) + "\n", encoding="utf-8")
    record(dst, "tool", "platformio", "tool-scons", version)


def supply_library(libdeps: Path, src: Path, manifest: Path, owner: str, into: str = "") -> None:
    """Copies a library's sources (into the subfolder `into` of the library,
    if given); `manifest` is its library.json (the sources' own, or one
    written here when they ship none)."""
    meta = json.loads(manifest.read_text(encoding="utf-8"))
    dst = libdeps / meta["name"]
    copy_tree(src, dst / into)
    if manifest.parent != src:
        shutil.copy(manifest, dst / "library.json")
    record(dst, "library", owner, meta["name"], meta["version"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("core_dir", type=Path)
    ap.add_argument("libdeps_env_dir", type=Path)
    ap.add_argument("--nanopb", type=Path, required=True, help="nanopb source tree (with library.json)")
    ap.add_argument("--googletest", type=Path, required=True, help="GoogleTest source tree")
    ap.add_argument("--eigen", type=Path, required=True, help="folder holding Eigen/ (Eigen's headers)")
    args = ap.parse_args()
    for label, tree, probe in (
        ("nanopb", args.nanopb, "library.json"),
        ("googletest", args.googletest, "googletest/src/gtest-all.cc"),
        ("Eigen", args.eigen, "Eigen/Core"),
    ):
        if not (tree / probe).is_file():
            sys.exit(f"pio supply: {label} sources not found ({tree / probe} missing); run tools/setup.sh")

    supply_platform(args.core_dir)
    supply_scons(args.core_dir)
    args.libdeps_env_dir.mkdir(parents=True, exist_ok=True)
    supply_library(args.libdeps_env_dir, args.googletest, HERE / "googletest" / "library.json", "google")
    supply_library(args.libdeps_env_dir, args.nanopb, args.nanopb / "library.json", "nanopb")
    # ArduinoEigen keeps Eigen's headers in ArduinoEigen/Eigen/ under its
    # root, the folder on the include path; the same here.
    supply_library(
        args.libdeps_env_dir,
        args.eigen / "Eigen",
        HERE / "arduinoeigen" / "library.json",
        "hideakitai",
        into="ArduinoEigen/Eigen",
    )
    supply_library(
        args.libdeps_env_dir,
        HERE / "arxtypetraits",
        HERE / "arxtypetraits" / "library.json",
        "hideakitai",
    )


if __name__ == "__main__":
    main()
