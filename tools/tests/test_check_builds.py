"""tools/check_builds.py: the repository's builds agree, and each kind of
drift between CMake and PlatformIO is reported."""

import shutil
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools"))

import check_builds  # noqa: E402  pylint: disable=wrong-import-position


def copy_project(dst: Path) -> Path:
    """The files the flags check reads, copied so that a test can change them."""
    for rel in ["platformio.ini", "cmake/firmware_flags.cmake", "cmake/arm-none-eabi.cmake", "tools/setup.sh"]:
        (dst / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(ROOT / rel, dst / rel)
    for lib in (ROOT / "firmware" / "lib").iterdir():
        for name in ("library.json", "CMakeLists.txt"):
            if (lib / name).is_file():
                (dst / "firmware" / "lib" / lib.name).mkdir(parents=True, exist_ok=True)
                shutil.copy(lib / name, dst / "firmware" / "lib" / lib.name / name)
    return dst


def edit(path: Path, old: str, new: str) -> None:
    text = path.read_text(encoding="utf-8")
    assert old in text, f"{old!r} not in {path}"
    path.write_text(text.replace(old, new, 1), encoding="utf-8")


def test_the_repository_builds_agree():
    assert check_builds.check_flags(ROOT) == []


# (file, text, replacement, a word every message about it must contain)
DRIFTS = [
    ("platformio.ini", "-Wall -Wextra -Wdouble-promotion -Wshadow", "-Wall -Wextra -Wdouble-promotion", "-Wshadow"),
    ("platformio.ini", "  -Os\n", "\n", "-Os"),
    ("platformio.ini", "  ${env.build_unflags}\n  -O2\n", "  ${env.build_unflags}\n", "-O2"),
    ("platformio.ini", "-fno-exceptions -fno-rtti\n", "-fno-exceptions\n", "-fno-rtti"),
    ("platformio.ini", "  -Werror\n", "\n", "-Werror"),
    ("platformio.ini", "-DPB_BUFFER_ONLY=1 -DPB_VALIDATE_UTF8=1", "-DPB_BUFFER_ONLY=1", "PB_VALIDATE_UTF8"),
    ("platformio.ini", "nanopb/Nanopb@0.4.7", "nanopb/Nanopb@0.4.9", "0.4.9"),
    ("platformio.ini", "board_build.f_cpu = 72000000L", "board_build.f_cpu = 96000000L", "f_cpu"),
    (
        "platformio.ini",
        "build_src_flags =\n  -Wconversion -Wno-sign-conversion",
        "build_src_flags =\n  -Wconversion",
        "-Wno-sign-conversion",
    ),
    ("cmake/firmware_flags.cmake", "-Wdouble-promotion -Wshadow)", "-Wdouble-promotion -Wshadow -Wundef)", "-Wundef"),
    ("cmake/firmware_flags.cmake", "-fno-threadsafe-statics)", ")", "-fno-threadsafe-statics"),
    ("cmake/firmware_flags.cmake", "set(CBLA_NANOPB_VERSION 0.4.7)", "set(CBLA_NANOPB_VERSION 0.4.8)", "0.4.8"),
    ("firmware/lib/board/library.json", '"-Wconversion",', "", "conversion"),
    ("firmware/lib/link/library.json", '"-Wno-sign-conversion"', '"-Wno-sign-conversion", "-O3"', "-O3"),
    ("tools/setup.sh", "NANOPB_VER=0.4.7", "NANOPB_VER=0.4.9", "setup.sh"),
    # the Teensy platform: pinned, and its code generation in CMake's target build
    ("platformio.ini", "platform = platformio/teensy@5.2.0", "platform = teensy", "platform"),
    ("platformio.ini", "platform = platformio/teensy@5.2.0", "platform = platformio/teensy@5.3.0", "5.3.0"),
    (
        "cmake/firmware_flags.cmake",
        "-mno-unaligned-access -fsingle-precision-constant)",
        "-fsingle-precision-constant)",
        "-mno-unaligned-access",
    ),
    (
        "cmake/firmware_flags.cmake",
        "-mno-unaligned-access -fsingle-precision-constant)",
        "-mno-unaligned-access)",
        "-fsingle-precision-constant",
    ),
    (
        "cmake/firmware_flags.cmake",
        "-fsingle-precision-constant)",
        "-fsingle-precision-constant -ffast-math)",
        "-ffast-math",
    ),
    (
        "cmake/arm-none-eabi.cmake",
        'CMAKE_CXX_FLAGS_INIT "-mthumb -mcpu=cortex-m4"',
        'CMAKE_CXX_FLAGS_INIT "-mthumb"',
        "-mcpu",
    ),
]


@pytest.mark.parametrize("rel,old,new,word", DRIFTS, ids=[f"{d[0]}:{d[3]}" for d in DRIFTS])
def test_each_drift_is_reported(tmp_path, rel, old, new, word):
    project = copy_project(tmp_path)
    assert check_builds.check_flags(project) == []  # the copy agrees before the edit
    edit(project / rel, old, new)
    msgs = check_builds.check_flags(project)
    assert msgs, "drift not reported"
    assert all(word in m for m in msgs), msgs


def test_every_platform_code_generation_flag_is_in_cmake_or_explained():
    """The table's rule itself: a code-generation flag of the platform missing
    from CMake's target build is reported unless its reason is written."""
    cm = check_builds.cmake_lists(ROOT / "cmake" / "firmware_flags.cmake")
    cmake_target = (
        check_builds.toolchain_cpu_flags(ROOT / "cmake" / "arm-none-eabi.cmake")
        + cm["CBLA_TARGET_CODEGEN_FLAGS"]
        + cm["CBLA_TEENSY31_PLATFORM_CODEGEN"]
        + cm["CBLA_FIRMWARE_CXX_FLAGS"]
        + cm["CBLA_TARGET_CXX_FLAGS"]
    )
    for flag in check_builds.TEENSY31_PLATFORM["codegen"]:
        assert flag in cmake_target or check_builds.TEENSY31_NOT_IN_CMAKE.get(flag), flag
    assert "-fpermissive" not in cmake_target


def ctest_list(suites: dict) -> dict:
    """ctest --show-only=json-v1's shape: one test per case, the suite's binary as command."""
    return {
        "tests": [
            {"name": case, "command": [f"/b/test/native/{suite}", f"--gtest_filter={case}"]}
            for suite, cases in suites.items()
            for case in cases
        ]
    }


def pio_report(suites: dict, skipped=()) -> dict:
    """`pio test --json-output-path`'s shape (one teensy31 entry skipped, as PlatformIO writes it)."""
    ran = [
        {
            "env_name": "native",
            "test_name": f"native/{s}",
            "status": "PASSED",
            "test_cases": [{"name": c, "status": "PASSED"} for c in cases],
        }
        for s, cases in suites.items()
    ]
    ran += [{"env_name": "native", "test_name": f"native/{s}", "status": "SKIPPED", "test_cases": []} for s in skipped]
    ran += [{"env_name": "teensy31", "test_name": f"native/{s}", "status": "SKIPPED", "test_cases": []} for s in suites]
    return {"test_suites": ran}


SUITES = {"test_bus": ["Rx.A", "Rx.B"], "test_board": ["Board.C"]}


def test_same_suites_and_cases_pass():
    assert check_builds.check_suites(ctest_list(SUITES), pio_report(SUITES)) == []


def test_a_suite_of_one_build_only_fails():
    pio = dict(SUITES, test_extra=["Extra.D"])
    msgs = check_builds.check_suites(ctest_list(SUITES), pio_report(pio))
    assert msgs == ["suite test_extra: PlatformIO only (CMake does not build it)"]
    msgs = check_builds.check_suites(
        ctest_list(SUITES), pio_report({"test_bus": SUITES["test_bus"]}, skipped=["test_board"])
    )
    assert msgs == ["suite test_board: CMake only (PlatformIO did not run it)"]


def test_a_case_of_one_build_only_fails():
    pio = dict(SUITES, test_bus=["Rx.A"])
    assert check_builds.check_suites(ctest_list(SUITES), pio_report(pio)) == ["test_bus: case Rx.B CMake only"]


def test_no_suite_at_all_fails():
    assert check_builds.check_suites({"tests": []}, pio_report({})) == ["no suite in ctest's list"]
