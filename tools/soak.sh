#!/usr/bin/env bash
# Fault-injected soak (tools/soak.py): builds cbla-sim with AddressSanitizer
# and UndefinedBehaviorSanitizer in its own build dir, then runs the soak4
# scenario for 60 s of real time against hostile socketcand clients and a
# well-behaved `cbla log`. Prints soak_<name>=<value> <unit> figures.
#
#   bash tools/soak.sh [build-dir]      (default build/asan)
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD=${1:-build/asan}
cmake -S . -B "$BUILD" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCBLA_SANITIZE=ON >/dev/null
cmake --build "$BUILD" -j "$(nproc)" --target cbla-sim
cd host && ../.venv/bin/python ../tools/soak.py --sim "../$BUILD/cbla-sim" ${SOAK_OUT:+--out "$SOAK_OUT"}
