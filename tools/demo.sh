#!/usr/bin/env bash
# Demo: run experiment 2 in the simulator and draw its figures.
#   tools/demo.sh [BUILD_DIR]      (default build/native)
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
build="${1:-$root/build/native}"
sim="$build/cbla-sim"
if [[ ! -x "$sim" ]]; then
  echo "demo: $sim not found; build first: cmake -S $root -B $build -G Ninja && cmake --build $build" >&2
  exit 1
fi
py="$root/.venv/bin/python"
[[ -x "$py" ]] || py=python3
run="$root/runs/exp2-$(date +%Y%m%d-%H%M%S)"
"$sim" exp2 --out "$run"
PYTHONPATH="$root/host${PYTHONPATH:+:$PYTHONPATH}" "$py" -m cbla.cli plot "$run" --out "$run/figures"
echo
echo "run folder: $run"
echo "  steps.csv, summary.json, trees/"
echo "figures:    $run/figures/{actions,mean_error,action_value,fig13}.png"
