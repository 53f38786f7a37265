#!/usr/bin/env bash
# Bounded libFuzzer run over the bus receive path (fuzz/fuzz_bus_rx.cpp).
#   tools/fuzz.sh [SECONDS]     default 60
# Builds with Debian's clang (-fsanitize=fuzzer,address,undefined) into
# build/fuzz, starts from the checked-in seeds in fuzz/corpus (new inputs go
# to build/fuzz/corpus, never into the tree), prints `fuzz_executions=N` and
# fails on any crash, sanitizer report or leak (reproducer in build/fuzz/artifacts).
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
SECONDS_TO_RUN=${1:-60}
if ! [[ $SECONDS_TO_RUN =~ ^[0-9]+$ ]] || ((SECONDS_TO_RUN < 1)); then
  echo "usage: tools/fuzz.sh SECONDS (a positive integer)" >&2
  exit 2
fi

OUT=$ROOT/build/fuzz
NANOPB_DIR=${NANOPB_DIR:-$ROOT/build/deps/nanopb-0.4.7}
CXX=${FUZZ_CXX:-clang++}
CC=${FUZZ_CC:-clang}
GEN=/usr/bin/nanopb_generator.py
for tool in "$CXX" "$CC" "$GEN"; do
  command -v "$tool" >/dev/null || { echo "fuzz: $tool not found; run tools/setup.sh" >&2; exit 1; }
done
[[ -f $NANOPB_DIR/pb_decode.c ]] || { echo "fuzz: nanopb runtime missing in $NANOPB_DIR; run tools/setup.sh" >&2; exit 1; }

mkdir -p "$OUT/gen" "$OUT/obj" "$OUT/corpus" "$OUT/artifacts"
"$GEN" -q --error-on-unmatched -I proto -D "$OUT/gen" -f proto/cbla.options proto/cbla.proto

SAN=(-fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)
DEFS=(-DPB_BUFFER_ONLY=1 -DPB_VALIDATE_UTF8=1)
INC=(-I firmware/lib/bus/include -I firmware/lib/cbla/include -I "$OUT/gen" -isystem "$NANOPB_DIR")
objs=()
# Library code as for the firmware (warnings are errors), instrumented for coverage.
for src in firmware/lib/bus/src/*.cpp; do
  o=$OUT/obj/$(basename "$src" .cpp).o
  "$CXX" -std=c++17 -g -O1 -fsanitize=fuzzer-no-link "${SAN[@]}" "${DEFS[@]}" "${INC[@]}" \
    -Wall -Wextra -Werror -Wshadow -Wconversion -Wno-sign-conversion -fno-exceptions -fno-rtti -c "$src" -o "$o"
  objs+=("$o")
done
for src in "$OUT/gen/cbla.pb.c" "$NANOPB_DIR"/pb_common.c "$NANOPB_DIR"/pb_encode.c "$NANOPB_DIR"/pb_decode.c; do
  o=$OUT/obj/$(basename "$src" .c).c.o
  "$CC" -g -O1 -fsanitize=fuzzer-no-link "${SAN[@]}" "${DEFS[@]}" "${INC[@]}" -c "$src" -o "$o"
  objs+=("$o")
done
"$CXX" -std=c++17 -g -O1 -fsanitize=fuzzer "${SAN[@]}" "${DEFS[@]}" "${INC[@]}" -Wall -Wextra -Werror \
  fuzz/fuzz_bus_rx.cpp "${objs[@]}" -o "$OUT/fuzz_bus_rx"

LOG=$OUT/fuzz.log
set +e
ASAN_OPTIONS=detect_leaks=1:abort_on_error=0 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
  "$OUT/fuzz_bus_rx" -max_total_time="$SECONDS_TO_RUN" -print_final_stats=1 -timeout=10 -rss_limit_mb=2048 \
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
