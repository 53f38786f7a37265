#!/usr/bin/env bash
# PlatformIO Core (PyPI's `platformio`, in .venv/) on a machine without the
# PlatformIO registry: a project-local core and workspace under build/, filled
# by tools/pio/supply.py with what the registry would have provided (the
# `native` platform, tool-scons, GoogleTest, Nanopb, ArduinoEigen) from PyPI
# and Debian.
# Nothing outside the repository changes. With internet, plain `pio` needs none
# of this.
#
#   bash tools/pio.sh test -e native        (what `make test` runs)
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
[[ -x .venv/bin/pio ]] || { echo "pio: .venv/bin/pio missing; run tools/setup.sh" >&2; exit 1; }
export PLATFORMIO_CORE_DIR=$ROOT/build/pio-core
export PLATFORMIO_WORKSPACE_DIR=$ROOT/build/pio
# no upgrade check nor telemetry: both would ask PlatformIO's servers
export PLATFORMIO_DISABLE_UPGRADE_CHECK=true
export PLATFORMIO_SETTING_ENABLE_TELEMETRY=no
# nanopb: the version pinned in platformio.ini, whose sources tools/setup.sh unpacks
# The Teensy build needs what only the PlatformIO registry has (platform-teensy,
# PJRC's GCC, Teensyduino): say so rather than let PlatformIO try the network.
env_given=false
for arg in "$@"; do [[ $arg == -e* || $arg == --environment* ]] && env_given=true; done
for arg in "$@" $([[ ${1:-} == run && $env_given == false ]] && echo teensy31); do  # default_envs
  if [[ $arg == teensy31 || $arg == -eteensy31 || $arg == --environment=teensy31 ]]; then
    echo "pio: the teensy31 env cannot be built offline: platformio/teensy@5.2.0, its toolchain" \
      "(toolchain-gccarmnoneeabi-teensy) and framework (framework-arduinoteensy) come only from the" \
      "PlatformIO registry; run plain \`pio run -e teensy31\` with internet (make target builds the" \
      "same code for the Cortex-M4 offline)" >&2
    exit 2
  fi
done
nanopb_version=$(sed -n 's|^ *nanopb/Nanopb@\([0-9.]*\)$|\1|p' platformio.ini)
.venv/bin/python tools/pio/supply.py "$PLATFORMIO_CORE_DIR" "$PLATFORMIO_WORKSPACE_DIR/libdeps/native" \
  --nanopb "build/deps/nanopb-$nanopb_version" --googletest /usr/src/googletest \
  --eigen /usr/include/eigen3
exec .venv/bin/pio "$@"
