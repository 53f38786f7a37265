#!/usr/bin/env bash
# Runs every benchmark executable; each prints `name=value unit` lines.
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD=${1:-build/native}
for b in "$BUILD"/bench/bench_*; do
  [[ -x $b ]] || continue
  echo "# $(basename "$b")"
  "$b"
done
# The paper's observations over 100 fresh seeds (the tests use seeds 1-10).
PY=.venv/bin/python
[[ -x $PY ]] || PY=python3
echo "# experiments (seeds 101-200)"
"$PY" -m cbla.experiments --seeds 101-200 --build-dir "$BUILD" --scenarios scenarios
# The live web view on a big simulated bus, shown in headless Chromium.
echo "# cbla web: memory per frame held for the log download"
"$PY" tools/bench_web_memory.py
echo "# cbla web (78-board row on the simulator, headless Chromium)"
"$PY" tools/bench_web.py "$BUILD"
