#!/usr/bin/env bash
# Runs every test of the project; what `make test` and CI run.
#   1. native build + GoogleTest suites (ctest)
#   2. Cortex-M4 build of the portable code, no heap linked
#   3. cppcheck over the firmware code
#   4. host pytest suites (drive the real simulator and python-can)
#   5. the emulated board under QEMU (make target), when present
#   6. a short fuzz run over the bus receive path, when present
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

stage "Cortex-M4 build (arm-none-eabi-g++, Teensy 3.1 flags)"
bash tools/build_arm.sh build/arm

stage "static analysis (cppcheck)"
bash tools/lint.sh

if compgen -G "host/tests/test_*.py" >/dev/null; then
  stage "host tests (pytest)"
  .venv/bin/python -m pytest -q host/tests
fi

if [[ -f tools/target.sh ]]; then
  stage "emulated board (QEMU)"
  bash tools/target.sh build/arm
fi

if [[ -f tools/fuzz.sh ]]; then
  stage "fuzz (short run)"
  bash tools/fuzz.sh "${FUZZ_SECONDS:-30}"
fi

echo
echo "all test stages passed"
