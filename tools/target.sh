#!/usr/bin/env bash
# The emulated board: builds the portable firmware (engine, plus the board
# application and bus layer when present) for the Teensy 3.1's Cortex-M4 with
# the Teensy platform flags, links it into a QEMU mps2-an386 image, runs a
# full cluster under `-icount` and prints the on-target figures. Also links
# the same objects with the MK20DX256's real memory limits (fails if the
# board would not fit) and runs the same cluster natively to compare the
# action digest.
#
# Fails if: a build or link fails, QEMU's exit status is non-zero, the
# digests differ, ram_static_bytes > 40960, the worst step > 3 600 000
# instructions, or the image links malloc / operator new.
#
#   bash tools/target.sh [build-dir]      (default build/arm)
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-build/arm}/target
mkdir -p "$OUT/obj"
ICOUNT_SHIFT=${ICOUNT_SHIFT:-0}
QEMU_TIMEOUT=${QEMU_TIMEOUT:-300}
RAM_BUDGET=40960
STEP_BUDGET=3600000

CXX=arm-none-eabi-g++
# Teensy platform flags (DESIGN.md "Toolchain facts") + the firmware warnings.
ARCH=(-mthumb -mcpu=cortex-m4)
FLAGS=("${ARCH[@]}" -D__MK20DX256__ -DARDUINO_TEENSY31 -DF_CPU=72000000L
  -fno-exceptions -fno-rtti -std=gnu++17 -Os -ffunction-sections -fdata-sections
  -fno-threadsafe-statics -Wall -Wextra -Werror -Wdouble-promotion -Wshadow
  -DICOUNT_SHIFT="$ICOUNT_SHIFT")
# nanopb: generated code for proto/cbla.proto and Debian's 0.4.7 runtime
# (tools/setup.sh fetches it); every file sees the same PB_ options.
NANOPB_DIR=${NANOPB_DIR:-build/deps/nanopb-0.4.7}
[[ -f $NANOPB_DIR/pb_decode.c ]] || { echo "target: nanopb runtime missing in $NANOPB_DIR; run tools/setup.sh" >&2; exit 1; }
mkdir -p "$OUT/gen"
/usr/bin/nanopb_generator.py -q --error-on-unmatched -I proto -D "$OUT/gen" -f proto/cbla.options proto/cbla.proto
PB_DEFS=(-DPB_BUFFER_ONLY=1 -DPB_VALIDATE_UTF8=1)
FLAGS+=("${PB_DEFS[@]}")
INCS=(-Ifirmware/target -I"$OUT/gen" -isystem "$NANOPB_DIR")
for d in firmware/lib/*/include; do INCS+=(-I"$d"); done
NANOPB_SRCS=("$OUT/gen/cbla.pb.c" "$NANOPB_DIR"/pb_common.c "$NANOPB_DIR"/pb_encode.c "$NANOPB_DIR"/pb_decode.c)
# Portable sources: every firmware library with sources, plus the cluster
# environment. (bus needs nanopb's runtime and generated code; added below
# when the board application uses it.)
PORTABLE_SRCS=(firmware/lib/cbla/src/*.cpp firmware/target/cluster_env.cpp)
# The board application, once it exists: the image then also runs the
# Board on an emulated Hal, and the MK20 size check links the Board.
if compgen -G "firmware/lib/board/src/*.cpp" >/dev/null; then
  FLAGS+=(-DTARGET_WITH_BOARD)
  PORTABLE_SRCS+=(firmware/lib/board/src/*.cpp firmware/lib/bus/src/*.cpp firmware/lib/link/src/*.cpp
    firmware/target/board_env.cpp)
fi
NATIVE_SRCS=("${PORTABLE_SRCS[@]}")

compile() {  # compile <src> -> prints object path
  local src=$1 obj="$OUT/obj/$(echo "$1" | tr / _).o" extra=()
  # The board application and this directory also hold to -Wconversion.
  case $src in firmware/lib/board/*|firmware/target/*) extra=(-Wconversion -Wno-sign-conversion) ;; esac
  $CXX "${FLAGS[@]}" "${extra[@]}" "${INCS[@]}" -c "$src" -o "$obj"
  echo "$obj"
}

portable_objs=()  # everything the QEMU image runs
mk20_objs=()      # the product's portable part: without the bare-engine cluster if the board exists
for s in "${PORTABLE_SRCS[@]}"; do
  o=$(compile "$s")
  portable_objs+=("$o")
  # Its static engines have constructors (kept by .init_array), so
  # --gc-sections cannot drop them: leave the file out instead.
  if [[ $s == firmware/target/cluster_env.cpp && " ${FLAGS[*]} " == *" -DTARGET_WITH_BOARD "* ]]; then continue; fi
  mk20_objs+=("$o")
done
# nanopb's C runtime: C, not C++, and not held to the project's warnings.
native_c_objs=()
for s in "${NANOPB_SRCS[@]}"; do
  o="$OUT/obj/$(basename "$s" .c).c.o"
  arm-none-eabi-gcc "${ARCH[@]}" -Os -ffunction-sections -fdata-sections "${PB_DEFS[@]}" "${INCS[@]}" -c "$s" -o "$o"
  portable_objs+=("$o")
  mk20_objs+=("$o")
  gcc -O2 "${PB_DEFS[@]}" "${INCS[@]}" -c "$s" -o "$OUT/obj/native_$(basename "$s" .c).o"
  native_c_objs+=("$OUT/obj/native_$(basename "$s" .c).o")
done
common_objs=("$(compile firmware/target/startup.cpp)" "$(compile firmware/target/semihost.cpp)")
qemu_obj=$(compile firmware/target/qemu_main.cpp)
mk20_obj=$(compile firmware/target/mk20_main.cpp)

LDFLAGS=("${ARCH[@]}" -nostartfiles --specs=nano.specs --specs=rdimon.specs -Wl,--gc-sections
  -Lfirmware/target)
$CXX "${LDFLAGS[@]}" -Tmps2_an386.ld -Wl,-Map="$OUT/qemu.map" \
  "${common_objs[@]}" "$qemu_obj" "${portable_objs[@]}" -lm -o "$OUT/qemu.elf"
# The real part's limits: this link fails ("region RAM/FLASH overflowed")
# if the board does not fit a Teensy 3.1 beside its core.
if ! $CXX "${LDFLAGS[@]}" -Tmk20dx256.ld -Wl,-Map="$OUT/mk20.map" \
  "${common_objs[@]}" "$mk20_obj" "${mk20_objs[@]}" -lm -o "$OUT/mk20.elf"; then
  echo; echo "target: FAIL: the board does not fit the MK20DX256 (256 KB flash, 64 KB RAM less the core's share)"
  exit 1
fi

for elf in "$OUT/qemu.elf" "$OUT/mk20.elf"; do
  if arm-none-eabi-nm -C "$elf" | grep -E " (malloc|_malloc_r|calloc|_calloc_r|realloc|_realloc_r|free|_free_r)$| operator (new|delete)"; then
    echo "target: FAIL: $elf links heap allocation (see above)"; exit 1
  fi
done

section() {  # section <elf> <name> -> size in bytes (0 if absent)
  arm-none-eabi-size -A "$1" | awk -v s="$2" '$1 == s { print $2; found = 1 } END { if (!found) print 0 }'
}
ELF=$OUT/mk20.elf
ram_static=$(( $(section "$ELF" .data) + $(section "$ELF" .bss) ))
flash=$(( $(section "$ELF" .text) + $(section "$ELF" .ARM.exidx) + $(section "$ELF" .init_array) + $(section "$ELF" .data) ))

# Native twin: same environment and engine, host compiler.
NATIVE_DEFS=()
[[ " ${FLAGS[*]} " == *" -DTARGET_WITH_BOARD "* ]] && NATIVE_DEFS=(-DTARGET_WITH_BOARD)
g++ -std=gnu++17 -O2 -Wall -Wextra -Werror "${NATIVE_DEFS[@]}" "${PB_DEFS[@]}" "${INCS[@]}" \
  firmware/target/native_main.cpp "${NATIVE_SRCS[@]}" "${native_c_objs[@]}" -o "$OUT/native_cluster"
native_out=$("$OUT/native_cluster")

set +e
qemu_out=$(timeout "$QEMU_TIMEOUT" qemu-system-arm -M mps2-an386 -nographic -monitor none \
  -semihosting-config enable=on,target=native -icount shift="$ICOUNT_SHIFT",sleep=off \
  -kernel "$OUT/qemu.elf" 2>&1)
qemu_rc=$?
set -e

echo "ram_static_bytes=$ram_static"
echo "flash_bytes=$flash"
echo "$qemu_out"
sed -n 's/^\(board_\)\{0,1\}digest=/native_&/p' <<<"$native_out"

fail=0
if [[ $qemu_rc -ne 0 ]]; then echo "target: FAIL: QEMU exit status $qemu_rc"; fail=1; fi
for key in digest board_digest; do
  q=$(sed -n "s/^$key=//p" <<<"$qemu_out")
  n=$(sed -n "s/^$key=//p" <<<"$native_out")
  [[ -z "$q" && -z "$n" ]] && continue  # board_digest only with the board application
  if [[ -z "$q" || "$q" != "$n" ]]; then
    echo "target: FAIL: $key on target (${q:-none}) != native (${n:-none})"; fail=1
  fi
done
if (( ram_static > RAM_BUDGET )); then
  echo "target: FAIL: ram_static_bytes $ram_static > $RAM_BUDGET"; fail=1
fi
for key in protocell_step_instr_max tentacle_step_instr_max split_step_instr_max; do
  v=$(sed -n "s/^$key=//p" <<<"$qemu_out")
  if [[ -z "$v" ]]; then echo "target: FAIL: $key missing"; fail=1; continue; fi
  if (( v > STEP_BUDGET )); then echo "target: FAIL: $key $v > $STEP_BUDGET instructions"; fail=1; fi
done
exit $fail
