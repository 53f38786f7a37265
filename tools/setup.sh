#!/usr/bin/env bash
# Installs everything the build, the tests and the demo need on a fresh
# Debian/Ubuntu machine, then prints nothing more than what it did.
#   - Debian packages: with apt-get when run as root, otherwise the exact
#     command to run is printed and the script stops.
#   - nanopb's C runtime (0.4.7, Debian source package) into build/deps/.
#   - Python packages into the project virtual environment .venv/, with
#     PlatformIO Core and the SCons it runs (tools/pio.sh supplies the rest).
# Idempotent: a second run only checks.
#
#   tools/setup.sh          everything (build, tests, lint, PlatformIO)
#   tools/setup.sh --demo   only what `make demo` runs: the simulator's build
#                           and the host package without its test/lint tools
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
DEMO=0
[[ "${1:-}" == "--demo" ]] && DEMO=1

# What building cbla-sim and drawing the figures need.
DEMO_APT_PACKAGES=(cmake ninja-build g++ make libgtest-dev googletest nanopb protobuf-compiler
  python3-venv xz-utils nlohmann-json3-dev libeigen3-dev fonts-dejavu-core)
APT_PACKAGES=("${DEMO_APT_PACKAGES[@]}"
  gcc-arm-none-eabi libnewlib-arm-none-eabi libstdc++-arm-none-eabi-newlib
  qemu-system-arm clang libclang-rt-14-dev cppcheck clang-tidy clang-format
  chromium chromium-driver)  # headless browser + WebDriver for the `cbla web` tests
((DEMO)) && APT_PACKAGES=("${DEMO_APT_PACKAGES[@]}")

missing=()
for p in "${APT_PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
  if [[ $(id -u) -eq 0 ]]; then
    echo "setup: installing Debian packages: ${missing[*]}"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
  else
    echo "setup: missing Debian packages. Run:"
    echo "  sudo apt-get update && sudo apt-get install -y ${missing[*]}"
    exit 1
  fi
fi

# nanopb runtime sources (pb_encode.c, pb_decode.c, pb_common.c) matching the
# Debian generator. Debian ships them only in its source package.
NANOPB_VER=0.4.7
NANOPB_DIR=$ROOT/build/deps/nanopb-$NANOPB_VER
if [[ ! -f $NANOPB_DIR/pb_decode.c ]]; then
  mkdir -p "$ROOT/build/deps/dl"
  if ! ls "$ROOT"/build/deps/dl/nanopb_${NANOPB_VER}.orig.tar.* >/dev/null 2>&1; then
    if ! apt-cache showsrc nanopb 2>/dev/null | grep -q "^Version: ${NANOPB_VER}"; then
      if [[ $(id -u) -ne 0 ]]; then
        echo "setup: nanopb sources need a deb-src entry; run this script as root once"; exit 1
      fi
      # deb-src twins of the machine's own deb entries (tools/deb_src.sh):
      # the same archives, wherever this machine takes its packages from.
      bash tools/deb_src.sh /etc/apt /etc/apt/sources.list.d
      apt-get update -qq
    fi
    (cd "$ROOT/build/deps/dl" && apt-get source --download-only -qq nanopb=${NANOPB_VER}-2 2>/dev/null \
      || apt-get source --download-only -qq nanopb)
  fi
  tar -C "$ROOT/build/deps" -xf "$(ls "$ROOT"/build/deps/dl/nanopb_${NANOPB_VER}.orig.tar.* | head -1)"
  echo "setup: nanopb $NANOPB_VER runtime in $NANOPB_DIR"
fi

# Python: one virtual environment for the host tool, tests and plotting.
if [[ ! -x $ROOT/.venv/bin/python ]]; then
  python3 -m venv "$ROOT/.venv"
fi
stamp=$ROOT/.venv/.cbla-installed            # host[test,dev]
demo_stamp=$ROOT/.venv/.cbla-installed-demo  # host alone (make demo)
fresh() { [[ -f $1 && ! host/pyproject.toml -nt $1 ]]; }
if ((DEMO)); then
  if ! fresh "$stamp" && ! fresh "$demo_stamp"; then
    # --no-compile: no .pyc for all of numpy and matplotlib up front (Python
    # compiles what the demo imports when it imports it).
    "$ROOT/.venv/bin/pip" install -q --disable-pip-version-check --no-compile -e host
    touch "$demo_stamp"
  fi
  exit 0  # no PlatformIO, no test or lint tools
fi
if ! fresh "$stamp"; then
  "$ROOT/.venv/bin/pip" install -q --upgrade pip >/dev/null
  "$ROOT/.venv/bin/pip" install -q -e "host[test,dev]"  # dev: ruff, mypy (tools/lint.sh)
  touch "$stamp"
fi

# PlatformIO Core and SCons, pinned together: PlatformIO 6.2.0 runs SCons
# 4.11.x as its tool-scons package (tools/pio/supply.py checks the pair).
PIO_PINS="platformio==6.2.0 scons==4.11.1"
pio_stamp=$ROOT/.venv/.cbla-pio-installed
if [[ "$(cat "$pio_stamp" 2>/dev/null)" != "$PIO_PINS" ]]; then
  # shellcheck disable=SC2086 # one word per pin
  "$ROOT/.venv/bin/pip" install -q $PIO_PINS
  echo "$PIO_PINS" >"$pio_stamp"
fi
