#!/usr/bin/env bash
# Builds the libFuzzer targets (tests/fuzz) with clang-14 + ASan + UBSan and
# runs each one for a bounded time. Fails if any fuzzer finds a crash, a
# leak, an out-of-memory or a timeout; the offending inputs are copied to
# tests/fuzz/regressions/<fuzzer>/, where the normal build's CTest tests
# (label "fuzz") replay them from then on.
#
#   deploy/fuzz.sh [SECONDS_PER_FUZZER]      default 60
#
# Environment: MUGSHOT_FUZZ_BUILD_DIR (default build-fuzz), MUGSHOT_FUZZ_JOBS
# (ninja -j, default 2), MUGSHOT_DATA_DIR (the shared sensor data, default
# ../shared/data; without it only the committed seeds are used),
# MUGSHOT_FUZZERS (space-separated subset to run), MUGSHOT_FUZZ_SEED
# (libFuzzer's -seed; default: from the checked-out commit, so a run repeats
# on the same commit and a new commit explores new mutations; never the
# clock).
# The grown corpus stays in $BUILD/fuzz/corpus/<fuzzer> and is reused by the
# next run; a summary table goes to $BUILD/fuzz/summary.md.
set -euo pipefail
cd "$(dirname "$0")/.."
root="$PWD"
secs="${1:-60}"
if ! [[ "$secs" =~ ^[0-9]+$ ]] || [ "$secs" -lt 1 ]; then
  echo "usage: deploy/fuzz.sh [SECONDS_PER_FUZZER]" >&2
  exit 2
fi
build="${MUGSHOT_FUZZ_BUILD_DIR:-build-fuzz}"
jobs="${MUGSHOT_FUZZ_JOBS:-2}"
data="${MUGSHOT_DATA_DIR:-$root/../shared/data}"
read -r -a fuzzers <<<"${MUGSHOT_FUZZERS:-fuzz_wire_depth fuzz_wire_color \
fuzz_wire_cluster fuzz_server_request fuzz_cli_pcd fuzz_cli_ply \
fuzz_core_degenerate}"

# Longest input per fuzzer: a bit above the largest real seed (a 640x480
# RVL frame is ~60 KB), so mutation time goes to realistic sizes.
# fuzz_core_degenerate reads a 48-byte cloud recipe; the bytes past it are
# ignored.
declare -A max_len=(
  [fuzz_wire_depth]=98304 [fuzz_wire_color]=65536 [fuzz_wire_cluster]=32768
  [fuzz_server_request]=65536 [fuzz_cli_pcd]=65536 [fuzz_cli_ply]=65536
  [fuzz_core_degenerate]=64)
seed="${MUGSHOT_FUZZ_SEED:-}"
if [ -z "$seed" ]; then
  head_hex="$(git rev-parse --short=7 HEAD 2>/dev/null || echo 1)"
  seed=$(( 16#$head_hex % 2147483647 + 1 ))
fi
if ! [[ "$seed" =~ ^[0-9]+$ ]] || [ "$seed" -lt 1 ]; then
  echo "fuzz: MUGSHOT_FUZZ_SEED must be a positive integer" >&2
  exit 2
fi
rss_limit_mb=1536   # ASan roughly doubles memory; malloc_limit follows it
timeout_s=25        # one input; ASan+UBSan builds are ~3x slower
# fuzz_core_degenerate's inputs reach a VGA frame of random depth through
# segmentation and descriptors: ~70 s of ASan CPU (~5 s in the normal
# build, whose bound tests/integration/cost_bound_test.cc checks).
declare -A timeouts=([fuzz_core_degenerate]=150)

export CCACHE_DIR="${CCACHE_DIR:-$HOME/.cache/ccache}"
# Let clones in different folders share the cache (CI builds a fresh clone).
export CCACHE_BASEDIR="$root" CCACHE_NOHASHDIR=1
if [ ! -f "$build/build.ninja" ]; then
  cmake -G Ninja -S . -B "$build" -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    -DCMAKE_C_COMPILER=clang-14 -DCMAKE_CXX_COMPILER=clang++-14 \
    -DMUGSHOT_BUILD_FUZZERS=ON -DMUGSHOT_BUILD_TESTS=ON \
    -DMUGSHOT_BUILD_BENCHMARKS=OFF -DMUGSHOT_DATA_DIR="$data" >/dev/null
fi
ninja -C "$build" -j "$jobs" "${fuzzers[@]}" fuzz_make_corpus

out="$build/fuzz"
seeds="$out/seeds"
mkdir -p "$out"
if [ -d "$data/pcl-scenes" ]; then
  rm -rf "$seeds"
  "$build/tests/fuzz/fuzz_make_corpus" "$data" "$seeds"
else
  echo "fuzz: no sensor data at $data; seeding from tests/fuzz/corpus only" >&2
  mkdir -p "$seeds"
fi

export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1"
summary="$out/summary.md"
{
  echo "| fuzzer | seconds | execs | exec/s | cov | ft | corpus | crashes |"
  echo "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"
} >"$summary"
failed=()
for f in "${fuzzers[@]}"; do
  bin="$build/tests/fuzz/$f"
  corpus="$out/corpus/$f"
  art="$out/artifacts/$f"
  regress="tests/fuzz/regressions/$f"
  log="$out/$f.log"
  mkdir -p "$corpus" "$art" "$seeds/$f"
  rm -f "$art"/*

  # Old crashes first: a regression that is back fails fast and clearly.
  mapfile -t old < <(find "$regress" -type f ! -name 'README*' 2>/dev/null | sort)
  if [ ${#old[@]} -gt 0 ]; then
    if ! "$bin" -rss_limit_mb="$rss_limit_mb" -timeout="${timeouts[$f]:-$timeout_s}" \
        "${old[@]}" >"$out/$f.replay.log" 2>&1; then
      echo "fuzz: $f: a saved regression fails again, see $out/$f.replay.log" >&2
      failed+=("$f")
      continue
    fi
  fi

  # libFuzzer writes new inputs to the first folder only; the committed
  # seeds stay untouched.
  dirs=("$corpus" "$seeds/$f")
  [ -d "tests/fuzz/corpus/$f" ] && dirs+=("tests/fuzz/corpus/$f")
  echo "fuzz: $f for ${secs}s, seed $seed"
  set +e
  "$bin" -seed="$seed" -max_total_time="$secs" -rss_limit_mb="$rss_limit_mb" \
    -max_len="${max_len[$f]:-65536}" -timeout="${timeouts[$f]:-$timeout_s}" \
    -print_final_stats=1 -artifact_prefix="$art/" \
    "${dirs[@]}" >"$log" 2>&1
  rc=$?
  set -e

  mapfile -t found < <(find "$art" -type f \( -name 'crash-*' -o -name 'leak-*' \
    -o -name 'oom-*' -o -name 'timeout-*' \) | sort)
  if [ ${#found[@]} -gt 0 ]; then
    mkdir -p "$regress"
    cp "${found[@]}" "$regress/"
  fi
  last="$(grep -E '#[0-9]+.*cov:' "$log" | tail -1 || true)"
  cov="$(sed -nE 's/.*cov: ([0-9]+).*/\1/p' <<<"$last")"
  ft="$(sed -nE 's/.* ft: ([0-9]+).*/\1/p' <<<"$last")"
  corp="$(sed -nE 's/.* corp: ([0-9]+\/[0-9A-Za-z]+).*/\1/p' <<<"$last")"
  execs="$(sed -nE 's/^stat::number_of_executed_units: *([0-9]+).*/\1/p' "$log")"
  eps="$(sed -nE 's/^stat::average_exec_per_sec: *([0-9]+).*/\1/p' "$log")"
  echo "| $f | $secs | ${execs:-?} | ${eps:-?} | ${cov:-?} | ${ft:-?} | ${corp:-?} | ${#found[@]} |" >>"$summary"
  if [ "$rc" -ne 0 ] || [ ${#found[@]} -gt 0 ]; then
    echo "fuzz: $f FAILED (exit $rc); inputs copied to $regress/, log $log" >&2
    # CI runs in a throw-away clone: the report and the input have to be in
    # its log, or the finding is lost.
    sed -n '/ERROR: \(AddressSanitizer\|LeakSanitizer\|libFuzzer\)\|runtime error\|fuzz invariant\|Assertion/,/^SUMMARY/p' \
      "$log" | head -n 60 >&2 || true
    for c in "${found[@]}"; do
      if [ "$(stat -c %s "$c")" -le 98304 ]; then
        echo "fuzz: input $(basename "$c"), to recover: base64 -d > $regress/$(basename "$c") <<'EOF'" >&2
        base64 -w 76 "$c" >&2
        echo "EOF" >&2
      fi
    done
    echo "fuzz: to repeat: MUGSHOT_FUZZERS=$f MUGSHOT_FUZZ_SEED=$seed deploy/fuzz.sh $secs" >&2
    failed+=("$f")
  fi
done

cat "$summary"
if [ ${#failed[@]} -gt 0 ]; then
  echo "fuzz: FAILED: ${failed[*]}" >&2
  exit 1
fi
echo "fuzz: all ${#fuzzers[@]} fuzzers clean"
