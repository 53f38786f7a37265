#!/usr/bin/env bash
# Demo: run experiment 2 in the simulator and draw its figures, installing and
# building only what that needs. Says what each phase does and how long it took.
#   tools/demo.sh [BUILD_DIR]      (default build/demo)
# The demo has its own build folder, compiled without debug information at
# -O1: a third less compile time than `make build`'s RelWithDebInfo, and the
# same run (the simulator's results do not depend on the optimisation level).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
build="${1:-$root/build/demo}"
cd "$root"
start=$SECONDS
phase_start=$SECONDS
phase() {  # phase N/4 "what it does"
  phase_start=$SECONDS
  echo "demo: [$1] $2"
}
done_phase() { echo "demo:      done in $((SECONDS - phase_start)) s"; }

phase 1/4 "setup: system packages check, nanopb runtime, .venv with the host package (no test or lint tools)"
bash tools/setup.sh --demo
done_phase

phase 2/4 "build: cbla-sim only (the simulator and the board code it runs), in $build"
cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release \
  -DCMAKE_CXX_FLAGS_RELEASE="-O1 -DNDEBUG" -DCMAKE_C_FLAGS_RELEASE="-O1 -DNDEBUG" >/dev/null
# Progress every 10 compile steps; the whole output goes to a log, shown if it fails.
log="$build/demo-build.log"
if ! cmake --build "$build" --target cbla-sim -j "$(nproc)" 2>&1 | tee "$log" |
  awk '/^\[[0-9]+\/[0-9]+\]/ { n++; last = $1 } n % 10 == 1 && /^\[/ { print "  compiled " $1; fflush() }
       END { if (last != "") print "  compiled " last }'; then
  echo "demo: the build failed; the end of $log:" >&2
  tail -n 30 "$log" >&2
  exit 1
fi
done_phase

run="$root/runs/exp2-$(date +%Y%m%d-%H%M%S)"
phase 3/4 "run: scenario exp2 (one cluster, 900 s of virtual time; a person steps in at 390 s) into $run"
"$build/cbla-sim" exp2 --out "$run"
done_phase

phase 4/4 "figures: cbla plot into $run/figures"
"$root/.venv/bin/python" -m cbla.cli plot "$run" --out "$run/figures"
done_phase

echo
echo "demo: finished in $((SECONDS - start)) s"
echo "run folder: $run"
echo "  steps.csv, summary.json, trees/, bus.log"
echo "figures:    $run/figures/{actions,mean_error,action_value,fig13}.png"
