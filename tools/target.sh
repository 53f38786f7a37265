#!/usr/bin/env bash
# The emulated board: CMake builds the portable firmware (engine, board
# application, bus, bus service, nanopb) for the Teensy 3.1's Cortex-M4 with
# the Teensy platform flags into a QEMU mps2-an386 image
# (firmware/target/CMakeLists.txt); this script runs a full cluster on it
# under `-icount` and prints the on-target figures. CMake also links the same
# objects with the MK20DX256's real memory limits (fails if the board would
# not fit) and builds the same cluster natively to compare the action digests.
#
# Fails if: a build or link fails, QEMU's exit status is non-zero, the
# digests differ, ram_static_bytes > 40960, a bare engine step > 3 600 000
# instructions, the steady steps above their targets (median Protocell step
# > 40 000 instructions, median board Tentacle tick > 150 000), any board
# tick > 900 000 instructions (25 % of the 50 ms
# Protocell period at 72 MHz) -- the forced worst tick (every engine of the
# cluster splitting a full pool at once, with a configuration write, without and with virtual inputs) and
# every tick after it included --, the forced case not forced (4 engines
# splitting, a store write), or the image links malloc / operator new.
#
#   bash tools/target.sh [arm-build-dir]   (default build/arm; the native
#                                          twin is built in $BUILD, build/native)
set -euo pipefail
cd "$(dirname "$0")/.."
ARM_BUILD=${1:-build/arm}
NATIVE_BUILD=${BUILD:-build/native}
ICOUNT_SHIFT=${ICOUNT_SHIFT:-0}
QEMU_TIMEOUT=${QEMU_TIMEOUT:-300}
RAM_BUDGET=40960
STEP_BUDGET=3600000
TICK_BUDGET=900000
STEADY_PROTOCELL_STEP=40000   # median bare Protocell step (issue 20 item 2)
STEADY_TENTACLE_TICK=150000   # median board tick that steps a Tentacle
mkdir -p "$ARM_BUILD"
LOG=$ARM_BUILD/target-build.log
quiet() {  # quiet <command>...: its output only if it fails
  if ! "$@" >"$LOG" 2>&1; then cat "$LOG"; return 1; fi
}

# The image: CMake with the arm-none-eabi toolchain file (the Teensy 3.1's
# CPU flags) and cmake/firmware_flags.cmake's firmware flags, which
# tools/check_builds.py holds to PlatformIO's teensy31 env.
quiet cmake -S . -B "$ARM_BUILD" -G Ninja -DCMAKE_TOOLCHAIN_FILE=cmake/arm-none-eabi.cmake \
  -DICOUNT_SHIFT="$ICOUNT_SHIFT"
quiet cmake --build "$ARM_BUILD" --target cbla_qemu
# The real part's limits: this link fails ("region RAM/FLASH overflowed")
# if the board does not fit a Teensy 3.1 beside its core.
if ! quiet cmake --build "$ARM_BUILD" --target cbla_mk20; then
  echo; echo "target: FAIL: the board does not fit the MK20DX256 (256 KB flash, 64 KB RAM less the core's share)"
  exit 1
fi
OUT=$ARM_BUILD/firmware/target
QEMU_ELF=$OUT/cbla_qemu.elf
MK20_ELF=$OUT/cbla_mk20.elf

for elf in "$QEMU_ELF" "$MK20_ELF"; do
  if arm-none-eabi-nm -C "$elf" | grep -E " (malloc|_malloc_r|calloc|_calloc_r|realloc|_realloc_r|free|_free_r)$| operator (new|delete)"; then
    echo "target: FAIL: $elf links heap allocation (see above)"; exit 1
  fi
done

section() {  # section <elf> <name> -> size in bytes (0 if absent)
  arm-none-eabi-size -A "$1" | awk -v s="$2" '$1 == s { print $2; found = 1 } END { if (!found) print 0 }'
}
ELF=$MK20_ELF
ram_static=$(( $(section "$ELF" .data) + $(section "$ELF" .bss) ))
flash=$(( $(section "$ELF" .text) + $(section "$ELF" .ARM.exidx) + $(section "$ELF" .init_array) + $(section "$ELF" .data) ))

# Native twin: same environment and firmware libraries, host compiler, in
# the native build.
quiet cmake -S . -B "$NATIVE_BUILD" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo
quiet cmake --build "$NATIVE_BUILD" --target cbla_native_cluster
native_out=$("$NATIVE_BUILD/firmware/target/cbla_native_cluster")

set +e
qemu_out=$(timeout "$QEMU_TIMEOUT" qemu-system-arm -M mps2-an386 -nographic -monitor none \
  -semihosting-config enable=on,target=native -icount shift="$ICOUNT_SHIFT",sleep=off \
  -kernel "$QEMU_ELF" 2>&1)
qemu_rc=$?
set -e

echo "ram_static_bytes=$ram_static B"
echo "flash_bytes=$flash B"
echo "$qemu_out"
sed -n 's/^\(board_\|worst_\|vi_board_\|vi_worst_\)\{0,1\}digest=/native_&/p' <<<"$native_out"
# Instructions as time on the MK20 (docs/firmware.md, "On-target figures"):
# 72 MHz core, flash at 24 MHz (F_CPU / 3) behind the flash controller's
# prefetch buffer and small cache; assumed 2 cycles per instruction on
# average (1 if every fetch hit), so ms = instructions x 2 / 72 000.
CPI_FLASH=2
while IFS='=' read -r key value; do
  [[ "$key" == *_instr_* && "$value" =~ ^[0-9]+$ ]] || continue
  awk -v k="${key/_instr_/_ms_}" -v v="$value" -v c="$CPI_FLASH" 'BEGIN { printf "%s=%.2f ms\n", k, v * c / 72000 }'
done <<<"$qemu_out"

fail=0
if [[ $qemu_rc -ne 0 ]]; then echo "target: FAIL: QEMU exit status $qemu_rc"; fail=1; fi
for key in digest board_digest worst_digest vi_board_digest vi_worst_digest; do
  q=$(sed -n "s/^$key=//p" <<<"$qemu_out")
  n=$(sed -n "s/^$key=//p" <<<"$native_out")
  if [[ -z "$q" || "$q" != "$n" ]]; then
    echo "target: FAIL: $key on target (${q:-none}) != native (${n:-none})"; fail=1
  fi
done
if (( ram_static > RAM_BUDGET )); then
  echo "target: FAIL: ram_static_bytes $ram_static > $RAM_BUDGET"; fail=1
fi
for key in protocell_step_instr_max tentacle_step_instr_max split_step_instr_max; do
  v=$(sed -n "s/^$key=\([^ ]*\).*/\1/p" <<<"$qemu_out")
  if [[ -z "$v" ]]; then echo "target: FAIL: $key missing"; fail=1; continue; fi
  if (( v > STEP_BUDGET )); then echo "target: FAIL: $key $v > $STEP_BUDGET instructions"; fail=1; fi
done
for key in board_protocell_tick_instr_max board_tentacle_tick_instr_max worst_tick_instr worst_tick_after_instr_max \
  vi_board_protocell_tick_instr_max vi_board_tentacle_tick_instr_max vi_worst_tick_instr vi_worst_tick_after_instr_max; do
  v=$(sed -n "s/^$key=\([^ ]*\).*/\1/p" <<<"$qemu_out")
  if [[ -z "$v" ]]; then echo "target: FAIL: $key missing"; fail=1; continue; fi
  if (( v > TICK_BUDGET )); then echo "target: FAIL: $key $v > $TICK_BUDGET instructions"; fail=1; fi
done
value() { sed -n "s/^$1=\([^ ]*\).*/\1/p" <<<"$qemu_out"; }  # a figure without its unit
# The steady step: what a board spends on most steps, far below the worst.
for check in "protocell_step_instr_median $STEADY_PROTOCELL_STEP" "board_tentacle_tick_instr_median $STEADY_TENTACLE_TICK"; do
  read -r key limit <<<"$check"
  v=$(value "$key")
  if [[ -z "$v" ]]; then echo "target: FAIL: $key missing"; fail=1; continue; fi
  if (( v > limit )); then echo "target: FAIL: $key $v > $limit instructions (steady-step target)"; fail=1; fi
done
for run in worst vi_worst; do  # without and with virtual inputs
  forced_engines=$(value ${run}_tick_splitting_engines)
  forced_pools=$(value ${run}_tick_full_pools)
  forced_writes=$(value ${run}_tick_config_writes)
  if [[ "${forced_engines:-0}" != 4 || "${forced_pools:-0}" != 4 || "${forced_writes:-0}" -lt 1 ]]; then
    echo "target: FAIL: the $run tick was not forced (engines splitting ${forced_engines:-?} of 4, full pools" \
      "${forced_pools:-?} of 4, store writes ${forced_writes:-?})"
    fail=1
  fi
done
exit $fail
