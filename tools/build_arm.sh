#!/usr/bin/env bash
# Compiles the portable firmware libraries for the Teensy 3.1's Cortex-M4
# (soft float, Teensy platform flags) with Debian's arm-none-eabi-g++, links
# firmware/target/link_check.cpp, and fails if the image contains heap
# allocation (malloc, operator new). Prints the image's section sizes.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-build/arm}
mkdir -p "$OUT/obj"
CXX=arm-none-eabi-g++
# Teensy platform flags (DESIGN.md) + the project's firmware warnings.
FLAGS=(-mthumb -mcpu=cortex-m4 -D__MK20DX256__ -DARDUINO_TEENSY31 -DF_CPU=72000000L
  -fno-exceptions -fno-rtti -std=gnu++17 -Os -ffunction-sections -fdata-sections
  -Wall -Wextra -Werror -Wdouble-promotion -Wshadow -fno-threadsafe-statics)
INCS=()
for d in firmware/lib/*/include; do INCS+=(-I"$d"); done
objs=()
for src in firmware/lib/cbla/src/*.cpp firmware/target/link_check.cpp; do
  obj="$OUT/obj/$(echo "$src" | tr / _).o"
  $CXX "${FLAGS[@]}" "${INCS[@]}" -c "$src" -o "$obj"
  objs+=("$obj")
done
$CXX -mthumb -mcpu=cortex-m4 --specs=nano.specs --specs=nosys.specs -Wl,--gc-sections \
  -Wl,-Map="$OUT/link_check.map" "${objs[@]}" -o "$OUT/link_check.elf"
if arm-none-eabi-nm -C "$OUT/link_check.elf" | grep -E " (malloc|_malloc_r|calloc|realloc|operator new|operator delete)" ; then
  echo "arm: FAIL: the image links heap allocation (see above)"; exit 1
fi
arm-none-eabi-size "$OUT/link_check.elf"
echo "arm: engine library builds for Cortex-M4 soft-float; no malloc/operator new linked"
