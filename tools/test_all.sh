#!/usr/bin/env bash
# Runs every test of the project; what `make test` and CI run.
#   1. native build + GoogleTest suites (ctest)
#   2. the same suites under PlatformIO (`pio test -e native`, with the
#      packages tools/pio.sh supplies), and the checks that CMake and
#      PlatformIO describe the same builds (suites and cases, firmware flags,
#      nanopb version; tools/check_builds.py and its tests)
#   3. static analysis: cppcheck and clang-tidy over the firmware code,
#      ruff and mypy over host/
#   4. host pytest suites (drive the real simulator and python-can), then
#      the web view's suites verbosely (browser tests in headless Chromium)
#   5. the emulated board: Cortex-M4 build with the Teensy flags, no heap,
#      the MK20DX256 memory limits, run under QEMU (make target)
#   6. a short fuzz run over the bus receive path
#   7. the fault-injected soak: sanitizer build of cbla-sim, faulty bus,
#      power cuts, hostile socketcand clients beside `cbla log` (~1.5 min)
# Stops at the first failing stage and exits non-zero.
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD=${BUILD:-build/native}
export CBLA_BUILD_DIR=$PWD/$BUILD

stage() { echo; echo "==== $*"; }

stage "native build"
cmake -S . -B "$BUILD" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo >/dev/null
cmake --build "$BUILD" -j "$(nproc)"

stage "native unit tests (GoogleTest via ctest)"
ctest --test-dir "$BUILD" --output-on-failure -j "$(nproc)"

stage "native unit tests under PlatformIO (pio test -e native)"
PIO_REPORT=build/pio/test-report.json
rm -f "$PIO_REPORT"
bash tools/pio.sh test -e native --json-output-path "$PWD/$PIO_REPORT"

stage "CMake and PlatformIO describe the same builds"
ctest --test-dir "$BUILD" --show-only=json-v1 >build/pio/ctest-tests.json
.venv/bin/python tools/check_builds.py suites --ctest-json build/pio/ctest-tests.json --pio-report "$PIO_REPORT"
.venv/bin/python tools/check_builds.py flags
.venv/bin/python -m pytest -q tools/tests

stage "static analysis (cppcheck, clang-tidy, ruff, mypy)"
bash tools/lint.sh

stage "host tests (pytest)"
.venv/bin/python -m pytest -q host/tests --ignore-glob='host/tests/test_web_*.py'

stage "web view: cbla web on the simulator, in headless Chromium (pytest, one line per test)"
.venv/bin/python -m pytest -v -p no:cacheprovider host/tests/test_web_*.py

stage "emulated board (Cortex-M4 under QEMU)"
bash tools/target.sh build/arm

stage "fuzz (short run)"
bash tools/fuzz.sh "${FUZZ_SECONDS:-30}"

stage "fault-injected soak (ASan/UBSan cbla-sim, 60 s real time)"
bash tools/soak.sh build/asan

echo
echo "all test stages passed"
