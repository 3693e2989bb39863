#!/bin/sh
# Runs every mugshot benchmark and the load generator.
#   tests/bench/run_all.sh BUILD_DIR [--tiny] [--out DIR] [--filter REGEX]
# Full run: medians of 5 repetitions (aggregates only), JSON per binary in
# DIR (default BUILD_DIR/bench-results), the load generator against a
# spawned mugshotd. --tiny: every case once on tiny inputs (CI smoke test,
# no timings checked). Needs ../shared/data (MUGSHOT_DATA_DIR overrides).
set -eu
if [ $# -lt 1 ]; then
  echo "usage: $0 BUILD_DIR [--tiny] [--out DIR] [--filter REGEX]" >&2
  exit 2
fi
build=$1
shift
tiny=0
out="$build/bench-results"
filter="."
while [ $# -gt 0 ]; do
  case "$1" in
    --tiny) tiny=1 ;;
    --out) out=$2; shift ;;
    --filter) filter=$2; shift ;;
    *) echo "unknown argument $1" >&2; exit 2 ;;
  esac
  shift
done
bin="$build/tests/bench"
mkdir -p "$out"

if [ "$tiny" = 1 ]; then
  gb_args="--benchmark_min_time=0.000001 --benchmark_repetitions=1"
  tiny_flag="--tiny"
else
  gb_args="--benchmark_min_time=0.2 --benchmark_repetitions=5 --benchmark_report_aggregates_only=true"
  tiny_flag=""
fi

cpu="$(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //')"
load_before="$(cut -d' ' -f1-3 /proc/loadavg)"
echo "== machine: $(nproc) cores, $cpu"
echo "== load: $(uptime)"
for b in knn_bench wire_bench scene_bench; do
  echo "== $b"
  # shellcheck disable=SC2086  # gb_args is a word list on purpose
  "$bin/$b" $tiny_flag $gb_args --benchmark_filter="$filter" \
    --benchmark_out="$out/$b.json" --benchmark_out_format=json
done
echo "== loadgen"
# loadgen replays the real milk scene; without the sensor data it is skipped
# (the micro-benchmarks above skip their data cases the same way).
data="${MUGSHOT_DATA_DIR:-$(dirname "$0")/../../../shared/data}"
if [ -f "$data/pcl-scenes/milk_cartoon_all_small_clorox.pcd" ]; then
  "$bin/loadgen" --spawn "$build/server/mugshotd" $tiny_flag \
    --workdir "$out/loadgen" --out "$out/loadgen.json"
else
  echo "loadgen skipped: sensor data not found in $data"
fi
echo "== load after: $(uptime)"
# What performance_doc.py says about the run: the machine and its load.
commit="$(git -C "$(dirname "$0")" rev-parse --short HEAD 2>/dev/null || echo unknown)"
cat > "$out/meta.json" <<EOF
{"date": "$(date -u +%Y-%m-%d)", "commit": "$commit", "cores": $(nproc),
 "cpu": "$cpu", "load_before": "$load_before",
 "load_after": "$(cut -d' ' -f1-3 /proc/loadavg)"}
EOF
if command -v python3 >/dev/null; then
  # The tiny run writes them too, so CTest's smoke run checks the generators.
  python3 "$(dirname "$0")/summarize.py" "$out" > "$out/summary.md"
  python3 "$(dirname "$0")/performance_doc.py" "$out" > "$out/PERFORMANCE.md"
  echo "== summary: $out/summary.md, $out/PERFORMANCE.md"
fi
