#!/usr/bin/env bash
# Runs every benchmark (tests/bench/run_all.sh: medians of 5 repetitions,
# each beside its same-process baseline, then the load generator against a
# spawned mugshotd) and rewrites docs/PERFORMANCE.md from the results with
# tests/bench/performance_doc.py. Run it on an otherwise idle machine; the
# file records the load.
#   deploy/benchmark.sh [BUILD_DIR]      default build (the default preset)
set -euo pipefail
cd "$(dirname "$0")/.."
build="${1:-build}"
export CCACHE_DIR="${CCACHE_DIR:-$HOME/.cache/ccache}" CCACHE_BASEDIR="$PWD" CCACHE_NOHASHDIR=1
[ -f "$build/build.ninja" ] || cmake --preset default >/dev/null
cmake --build "$build" --target benchmarks mugshotd
out="$build/bench-results"
rm -rf "$out"
tests/bench/run_all.sh "$build" --out "$out"
python3 tests/bench/performance_doc.py "$out" > docs/PERFORMANCE.md
echo "benchmark: docs/PERFORMANCE.md written from $out"
