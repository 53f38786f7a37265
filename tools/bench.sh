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
