#!/usr/bin/env bash
# Static analysis; any finding fails the build (`make lint`, and a stage of
# `make test`, so CI).
#   firmware/  cppcheck: portable libraries, the Teensy layer (Arduino headers
#              are not present here, so missing includes are allowed) and the
#              emulated-board image;
#              clang-tidy (.clang-tidy) over every firmware file the native
#              build compiles, with its compile commands
#   host/      ruff (lint) and mypy (types), configured in host/pyproject.toml
#   format     clang-format (.clang-format) over the C++, ruff format over all
#              Python (tools/, fuzz/ and test/ as well: ruff.toml); the
#              generated wire tables are checked against proto/ instead
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD=${BUILD:-build/native}

INCS=()
for d in firmware/lib/*/include; do INCS+=(-I "$d"); done
SRCS=(firmware/lib/*/src firmware/target firmware/src)
cppcheck --quiet --error-exitcode=1 --std=c++17 --language=c++ \
  --enable=warning,performance,portability --inline-suppr \
  --suppress=missingIncludeSystem --suppress=missingInclude --suppress=unmatchedSuppression \
  -i build "${INCS[@]}" "${SRCS[@]}"
echo "lint: cppcheck clean over ${SRCS[*]}"

# clang-tidy needs the native build's compile commands (and its generated
# nanopb header). firmware/src is Teensy-only (no Arduino headers here) and
# the image's startup/semihosting files are ARM-only: cppcheck covers those.
cmake -S . -B "$BUILD" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo >/dev/null
cmake --build "$BUILD" --target cbla_bus_pb >/dev/null
TIDY_SRCS=(firmware/lib/cbla/src/*.cpp firmware/lib/board/src/*.cpp firmware/lib/bus/src/*.cpp firmware/lib/link/src/*.cpp
  firmware/target/cluster_env.cpp firmware/target/board_env.cpp firmware/target/native_main.cpp
  firmware/sim/*/*.cpp)
if ! run-clang-tidy -quiet -p "$BUILD" -j "$(nproc)" "${TIDY_SRCS[@]}" >"$BUILD/clang-tidy.log" 2>&1; then
  grep -E "(warning|error):" "$BUILD/clang-tidy.log" | sort -u || cat "$BUILD/clang-tidy.log"
  echo "lint: FAIL: clang-tidy findings (full output in $BUILD/clang-tidy.log)"; exit 1
fi
echo "lint: clang-tidy clean over ${#TIDY_SRCS[@]} firmware files"

.venv/bin/python tools/gen_wire_tables.py --check
echo "lint: generated wire tables match proto/cbla.proto"

# Formatting: clang-format (.clang-format) over the C++ but the generated
# tables, ruff format over all Python (host/pyproject.toml, ruff.toml).
mapfile -t CXX < <(git ls-files 'firmware/*.cpp' 'firmware/*.h' 'test/*.cpp' 'test/*.h' 'bench/*.cpp' 'fuzz/*.cpp' |
  grep -v -e '^firmware/lib/bus/include/bus/wire_' -e '^firmware/lib/cbla/include/cbla/param_ids.h$')
if ! clang-format --dry-run -Werror "${CXX[@]}" 2>"$BUILD/clang-format.log"; then
  grep -E "error:" "$BUILD/clang-format.log" | sed -E 's/:[0-9]+:[0-9]+: error:.*//' | sort -u | sed 's/^/  not formatted: /'
  echo "lint: FAIL: run clang-format -i on the files above"; exit 1
fi
echo "lint: clang-format clean over ${#CXX[@]} C++ files"
mapfile -t PY_OTHER < <(git ls-files '*.py' | grep -v '^host/')
if ! .venv/bin/ruff format --check --quiet host "${PY_OTHER[@]}"; then
  echo "lint: FAIL: run .venv/bin/ruff format on the files above"; exit 1
fi
.venv/bin/ruff check --quiet "${PY_OTHER[@]}"
echo "lint: ruff format clean over host/ and ${#PY_OTHER[@]} other Python files; ruff check clean over those"

(cd host && ../.venv/bin/ruff check --quiet . && ../.venv/bin/mypy --no-error-summary)
echo "lint: ruff and mypy clean over host/"
