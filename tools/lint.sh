#!/usr/bin/env bash
# cppcheck over the firmware code (portable libraries and Teensy layer).
# Any finding fails the build.
set -euo pipefail
cd "$(dirname "$0")/.."
INCS=()
for d in firmware/lib/*/include; do INCS+=(-I "$d"); done
SRCS=(firmware/lib/*/src)
cppcheck --quiet --error-exitcode=1 --std=c++17 --language=c++ \
  --enable=warning,performance,portability --inline-suppr \
  --suppress=missingIncludeSystem --suppress=unmatchedSuppression \
  -i build "${INCS[@]}" "${SRCS[@]}"
echo "lint: cppcheck clean over ${SRCS[*]}"
