"""The project's two build systems must describe the same builds. Two checks,
run by `make test` (tools/test_all.sh):

  flags    the firmware's warning and code-generation flags, defines and
           nanopb version of CMake (cmake/firmware_flags.cmake) against
           platformio.ini (read with PlatformIO's own parser), the library.json
           files of firmware/lib and tools/setup.sh
  suites   the GoogleTest suites and their test cases that CMake's ctest runs
           against those `pio test -e native` ran (its JSON report): a suite or
           case in one build and not the other fails

  python tools/check_builds.py flags [--project DIR]
  python tools/check_builds.py suites --ctest-json FILE --pio-report FILE

Prints one line per difference and exits 1 if there is any.
"""

import argparse
import json
import re
import shlex
import subprocess
import sys
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

# CMakeLists.txt: C++17 everywhere, with GNU extensions in the target build,
# the one platformio.ini describes.
PIO_CXX_STD = "-std=gnu++17"
# Appended by the Teensy platform after build_flags; would override -Os.
TEENSY_PLATFORM_OPT = "-O2"

# The Teensy platform platformio.ini pins, and the compiler flags its builder
# (builder/frameworks/arduino.py of that version) gives a teensy31 build
# besides build_flags, sorted by what they change. Read from the platform's
# source for this version; a new pin needs the table read again.
TEENSY_PLATFORM = "platformio/teensy@5.2.0"
TEENSY31_PLATFORM = {
    # how the code is generated: each must be in CMake's target build (the
    # QEMU image), or in TEENSY31_NOT_IN_CMAKE with the reason
    "codegen": [
        "-mthumb",
        "-mcpu=cortex-m4",
        "-ffunction-sections",
        "-fdata-sections",
        "-mno-unaligned-access",
        "-fsingle-precision-constant",
        "-fno-exceptions",
        "-fno-rtti",
        "-felide-constructors",
        "-fpermissive",
        TEENSY_PLATFORM_OPT,
    ],
    # diagnostics only: the same instructions with or without them
    "warnings": ["-Wall", "-Wno-error=narrowing", "-Wno-psabi", "-Wno-maybe-uninitialized"],
    # read by the linker only (the platform passes it with the compile flags)
    "link": ["-nostdlib"],
}
TEENSY31_NOT_IN_CMAKE = {
    TEENSY_PLATFORM_OPT: "unflagged in platformio.ini (build_unflags), so -Os holds in both builds",
    # -fpermissive turns some errors about non-conforming code into warnings;
    # it changes what is accepted, not how accepted code compiles: code that
    # compiles without it (CMake's builds, with -Werror) compiles to the same
    # instructions with it
    "-fpermissive": "not code generation: accepts non-conforming code with a warning; CMake's stricter builds "
    "leave it out",
    "-felide-constructors": "GCC's default (copy elision on), mandatory in C++17: no effect",
}


def cmake_lists(flags_file: Path) -> dict:
    """The lists cmake/firmware_flags.cmake defines, as CMake itself reads them."""
    out = subprocess.run(["cmake", "-P", str(flags_file)], capture_output=True, text=True, check=True)
    lists = {}
    for line in out.stderr.splitlines():
        name, sep, value = line.partition("=")
        if sep and name.startswith("CBLA_"):
            lists[name] = value.split(";") if value else []
    return lists


def pio_tokens(values) -> list:
    """platformio.ini option values (a list of lines, or one string) as flags."""
    if isinstance(values, str):
        values = [values]
    return [tok for line in values for tok in shlex.split(line)]


def differ(where: str, got: list, want: list) -> list:
    """One message per flag missing or extra (order does not matter, repeats do)."""
    got_c, want_c = Counter(got), Counter(want)
    msgs = [f"{where}: missing {f} (CMake has it)" for f in sorted((want_c - got_c).elements())]
    msgs += [f"{where}: {f} is not in CMake's build" for f in sorted((got_c - want_c).elements())]
    return msgs


def split_flags(tokens: list):
    """(defines without -D, -std flags, -l flags, everything else but -I)."""
    tokens = [t for i, t in enumerate(tokens) if not t.startswith("-I") and (i == 0 or tokens[i - 1] != "-I")]
    defines = [t[2:] for t in tokens if t.startswith("-D")]
    std = [t for t in tokens if t.startswith("-std=")]
    libs = [t for t in tokens if t.startswith("-l")]
    other = [t for t in tokens if not t.startswith(("-D", "-std=", "-l"))]
    return defines, std, libs, other


def check_flags(project: Path) -> list:
    from platformio.project.config import ProjectConfig  # pylint: disable=import-outside-toplevel

    cm = cmake_lists(project / "cmake" / "firmware_flags.cmake")
    ini = ProjectConfig(str(project / "platformio.ini"), parse_extra=False)
    msgs = []

    def opt(env, name):
        return ini.get(f"env:{env}", name) if ini.has_option(f"env:{env}", name) else []

    # teensy31: the QEMU image's flags (target build)
    defines, std, _, other = split_flags(pio_tokens(opt("teensy31", "build_flags")))
    msgs += differ("teensy31 build_flags", other, cm["CBLA_FIRMWARE_WARNINGS"] + cm["CBLA_TARGET_CODEGEN_FLAGS"])
    msgs += differ("teensy31 build_flags -D", defines, cm["CBLA_NANOPB_DEFINITIONS"])
    if std != [PIO_CXX_STD]:
        msgs.append(f"teensy31 build_flags: C++ standard {std}, CMake builds {PIO_CXX_STD}")
    msgs += differ(
        "teensy31 custom_cxx_flags",
        pio_tokens(opt("teensy31", "custom_cxx_flags")),
        cm["CBLA_FIRMWARE_CXX_FLAGS"] + cm["CBLA_TARGET_CXX_FLAGS"],
    )
    if TEENSY_PLATFORM_OPT not in pio_tokens(opt("teensy31", "build_unflags")):
        msgs.append(
            f"teensy31 build_unflags: {TEENSY_PLATFORM_OPT} not removed, the platform's "
            f"{TEENSY_PLATFORM_OPT} overrides {cm['CBLA_TARGET_CODEGEN_FLAGS'][0]}"
        )
    msgs += differ(
        "teensy31 build_src_flags", pio_tokens(opt("teensy31", "build_src_flags")), cm["CBLA_STRICT_WARNINGS"]
    )
    msgs += check_teensy_platform(project, ini, cm)
    f_cpu = [d for d in cm["CBLA_TEENSY31_DEFINITIONS"] if d.startswith("F_CPU=")]
    if [f"F_CPU={ini.get('env:teensy31', 'board_build.f_cpu')}"] != f_cpu:
        msgs.append(f"teensy31 board_build.f_cpu differs from CMake's {f_cpu}")

    # native: the same warnings, as errors (the simulator and the tests use
    # exceptions, and PlatformIO's build_flags reach every file)
    defines, std, _, other = split_flags(pio_tokens(opt("native", "build_flags")))
    msgs += differ("native build_flags", other, cm["CBLA_FIRMWARE_WARNINGS"] + cm["CBLA_FIRMWARE_WERROR"])
    msgs += differ(
        "native build_flags -D",
        [d for d in defines if not d.startswith("CBLA_SOURCE_DIR=")],
        cm["CBLA_NANOPB_DEFINITIONS"],
    )

    # the firmware libraries' own flags (PlatformIO adds them to the env's):
    # the conversion warnings where CMake links cbla_firmware_strict
    for manifest in sorted((project / "firmware" / "lib").glob("*/library.json")):
        where = str(manifest.relative_to(project))
        flags = pio_tokens(json.loads(manifest.read_text(encoding="utf-8")).get("build", {}).get("flags", []))
        extra = set(flags) - set(cm["CBLA_FIRMWARE_WARNINGS"] + cm["CBLA_STRICT_WARNINGS"])
        msgs += [f"{where}: {f} is not in CMake's build" for f in sorted(extra)]
        cmake_file = manifest.parent / "CMakeLists.txt"
        strict_cmake = cmake_file.is_file() and "cbla_firmware_strict" in cmake_file.read_text(encoding="utf-8")
        strict_pio = set(cm["CBLA_STRICT_WARNINGS"]) <= set(flags)
        if strict_cmake != strict_pio:
            msgs.append(
                f"{where}: conversion warnings {' '.join(cm['CBLA_STRICT_WARNINGS'])} "
                f"{'missing' if strict_cmake else 'present'}, CMake "
                f"{'has' if strict_cmake else 'does not have'} them"
            )

    # one nanopb everywhere
    want = cm["CBLA_NANOPB_VERSION"][0]
    for env in ini.envs():
        for dep in opt(env, "lib_deps"):
            m = re.fullmatch(r"nanopb/Nanopb@(\S+)", dep)
            if m and m.group(1) != want:
                msgs.append(f"{env} lib_deps: {dep}, CMake builds nanopb {want}")
    setup = re.search(r"^NANOPB_VER=(\S+)$", (project / "tools" / "setup.sh").read_text(encoding="utf-8"), re.M)
    if not setup or setup.group(1) != want:
        msgs.append(f"tools/setup.sh NANOPB_VER: {setup.group(1) if setup else 'missing'}, CMake builds nanopb {want}")
    return msgs


def toolchain_cpu_flags(toolchain: Path) -> list:
    """CMAKE_CXX_FLAGS_INIT of the arm-none-eabi toolchain file (the CPU flags)."""
    m = re.search(r'^set\(CMAKE_CXX_FLAGS_INIT "([^"]*)"\)', toolchain.read_text(encoding="utf-8"), re.M)
    return m.group(1).split() if m else []


def check_teensy_platform(project: Path, ini, cm: dict) -> list:
    """The teensy31 env's platform is the pinned one the table describes, and
    CMake's target build generates code as that platform does."""
    msgs = []
    platform = ini.get("env:teensy31", "platform") if ini.has_option("env:teensy31", "platform") else ""
    if platform != TEENSY_PLATFORM:
        msgs.append(
            f"teensy31 platform: {platform or 'missing'}, the flags compared are those of {TEENSY_PLATFORM} "
            "(pin it, or read the new version's builder into TEENSY31_PLATFORM)"
        )
    cmake_target = (
        toolchain_cpu_flags(project / "cmake" / "arm-none-eabi.cmake")
        + cm["CBLA_TARGET_CODEGEN_FLAGS"]
        + cm.get("CBLA_TEENSY31_PLATFORM_CODEGEN", [])
        + cm["CBLA_FIRMWARE_CXX_FLAGS"]
        + cm["CBLA_TARGET_CXX_FLAGS"]
    )
    for flag in TEENSY31_PLATFORM["codegen"]:
        if flag not in cmake_target and flag not in TEENSY31_NOT_IN_CMAKE:
            msgs.append(f"teensy31 platform flag {flag}: not in CMake's target build (cmake/firmware_flags.cmake)")
    platform_flags = {f for flags in TEENSY31_PLATFORM.values() for f in flags}
    for flag in cm.get("CBLA_TEENSY31_PLATFORM_CODEGEN", []):
        if flag not in platform_flags:
            msgs.append(f"CBLA_TEENSY31_PLATFORM_CODEGEN {flag}: {TEENSY_PLATFORM} does not add it")
    return msgs


def ctest_cases(ctest_json: dict) -> dict:
    """{suite: {case, ...}} from `ctest --show-only=json-v1`: the suite is the
    executable test_<suite>, the case gtest_discover_tests's Suite.Case."""
    suites = {}
    for test in ctest_json.get("tests", []):
        suite = Path(test["command"][0]).name
        suites.setdefault(suite, set()).add(test["name"])
    return suites


def pio_cases(report: dict, env: str = "native") -> dict:
    """{suite: {case, ...}} of the suites PlatformIO ran in `env`."""
    suites = {}
    for suite in report.get("test_suites", []):
        if suite["env_name"] != env or suite["status"] == "SKIPPED":
            continue
        suites[Path(suite["test_name"]).name] = {case["name"] for case in suite["test_cases"]}
    return suites


def check_suites(ctest_json: dict, report: dict) -> list:
    cm, pio = ctest_cases(ctest_json), pio_cases(report)
    msgs = [f"suite {s}: CMake only (PlatformIO did not run it)" for s in sorted(cm.keys() - pio.keys())]
    msgs += [f"suite {s}: PlatformIO only (CMake does not build it)" for s in sorted(pio.keys() - cm.keys())]
    for s in sorted(cm.keys() & pio.keys()):
        msgs += [f"{s}: case {c} CMake only" for c in sorted(cm[s] - pio[s])]
        msgs += [f"{s}: case {c} PlatformIO only" for c in sorted(pio[s] - cm[s])]
    if not cm:
        msgs.append("no suite in ctest's list")
    return msgs


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="check", required=True)
    fl = sub.add_parser("flags")
    fl.add_argument("--project", type=Path, default=ROOT)
    su = sub.add_parser("suites")
    su.add_argument("--ctest-json", type=Path, required=True)
    su.add_argument("--pio-report", type=Path, required=True)
    args = ap.parse_args(argv)

    if args.check == "flags":
        msgs = check_flags(args.project)
        ok = "the firmware flags, defines and nanopb version agree (CMake, platformio.ini, library.json)"
    else:
        ctest = json.loads(args.ctest_json.read_text(encoding="utf-8"))
        report = json.loads(args.pio_report.read_text(encoding="utf-8"))
        msgs = check_suites(ctest, report)
        n = ctest_cases(ctest)
        ok = f"{len(n)} suites, {sum(map(len, n.values()))} cases: the same under CMake and PlatformIO"
    for m in msgs:
        print(f"check_builds: {m}")
    if msgs:
        return 1
    print(f"check_builds: {ok}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
