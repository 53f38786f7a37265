#!/usr/bin/env bash
# cppcheck over the firmware code: portable libraries, the Teensy layer
# (Arduino headers are not present here, so missing includes are allowed)
# and the emulated-board image.
# Any finding fails the build.
set -euo pipefail
cd "$(dirname "$0")/.."
INCS=()
for d in firmware/lib/*/include; do INCS+=(-I "$d"); done
SRCS=(firmware/lib/*/src firmware/target firmware/src)
cppcheck --quiet --error-exitcode=1 --std=c++17 --language=c++ \
  --enable=warning,performance,portability --inline-suppr \
  --suppress=missingIncludeSystem --suppress=missingInclude --suppress=unmatchedSuppression \
  -i build "${INCS[@]}" "${SRCS[@]}"
echo "lint: cppcheck clean over ${SRCS[*]}"
