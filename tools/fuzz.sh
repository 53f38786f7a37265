#!/usr/bin/env bash
# Bounded libFuzzer run over the bus receive path (fuzz/fuzz_bus_rx.cpp).
#   tools/fuzz.sh [SECONDS]     default 60
# CMake builds it with Debian's clang (-fsanitize=fuzzer,address,undefined)
# into build/fuzz (-DCBLA_FUZZ=ON); the run starts from the checked-in seeds
# in fuzz/corpus (new inputs go to build/fuzz/corpus, never into the tree),
# prints `fuzz_executions=N` and fails on any crash, sanitizer report or leak
# (reproducer in build/fuzz/artifacts).
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
SECONDS_TO_RUN=${1:-60}
if ! [[ $SECONDS_TO_RUN =~ ^[0-9]+$ ]] || ((SECONDS_TO_RUN < 1)); then
  echo "usage: tools/fuzz.sh SECONDS (a positive integer)" >&2
  exit 2
fi

OUT=$ROOT/build/fuzz
CXX=${FUZZ_CXX:-clang++}
CC=${FUZZ_CC:-clang}
for tool in "$CXX" "$CC"; do
  command -v "$tool" >/dev/null || { echo "fuzz: $tool not found; run tools/setup.sh" >&2; exit 1; }
done

# CMake's fuzz build (CBLA_FUZZ): the bus library with the firmware's flags
# (warnings are errors), nanopb, the harness; all instrumented.
mkdir -p "$OUT/corpus" "$OUT/artifacts"
BUILD_LOG=$OUT/build.log
if ! { cmake -S . -B "$OUT" -G Ninja -DCBLA_FUZZ=ON -DCMAKE_C_COMPILER="$CC" -DCMAKE_CXX_COMPILER="$CXX" &&
       cmake --build "$OUT" --target fuzz_bus_rx; } >"$BUILD_LOG" 2>&1; then
  cat "$BUILD_LOG" >&2; echo "fuzz: build failed" >&2; exit 1
fi
FUZZER=$OUT/fuzz/fuzz_bus_rx

LOG=$OUT/fuzz.log
set +e
ASAN_OPTIONS=detect_leaks=1:abort_on_error=0 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
  "$FUZZER" -max_total_time="$SECONDS_TO_RUN" -print_final_stats=1 -timeout=10 -rss_limit_mb=2048 \
  -max_len=4096 -artifact_prefix="$OUT/artifacts/" "$OUT/corpus" fuzz/corpus >"$LOG" 2>&1
rc=$?
set -e

execs=$(sed -n 's/^stat::number_of_executed_units: *\([0-9]*\).*/\1/p' "$LOG" | tail -1)
echo "fuzz_executions=${execs:-0}"
if ((rc != 0)) || grep -qE "ERROR: (AddressSanitizer|LeakSanitizer|libFuzzer)|runtime error:|==ERROR" "$LOG"; then
  echo "fuzz: FAILED (exit $rc); log $LOG, reproducer in $OUT/artifacts/" >&2
  grep -E "ERROR|runtime error|SUMMARY|Test unit written" "$LOG" | head -20 >&2
  exit 1
fi
echo "fuzz_corpus_inputs=$(ls "$OUT/corpus" | wc -l)"
