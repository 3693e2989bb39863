#!/usr/bin/env bash
# Builds mugshot and runs every test with CTest.
#   deploy/test.sh            the default RelWithDebInfo build (build/)
#   deploy/test.sh asan       ASan+UBSan build (build-asan/)
#   deploy/test.sh tsan       TSan build (build-tsan/)
# Extra arguments after the preset go to ctest (e.g. -R Wire, -L integration).
# MUGSHOT_TARGETS="a b" builds only those targets (then pass a matching -R).
# MUGSHOT_DATA_REQUIRED=1 makes missing sensor data (../shared/data) and any
# skipped test that is not an opt-in a failure (CI sets it).
set -euo pipefail
cd "$(dirname "$0")/.."
preset="${1:-default}"
shift || true

export CCACHE_DIR="${CCACHE_DIR:-$HOME/.cache/ccache}"
export CCACHE_MAXSIZE="${CCACHE_MAXSIZE:-5G}"
# Let clones in different folders share the cache (CI builds a fresh clone).
export CCACHE_BASEDIR="$PWD"
export CCACHE_NOHASHDIR=1
jobs="$(nproc)"

cmake --preset "$preset" >/dev/null
if [ -n "${MUGSHOT_TARGETS:-}" ]; then
  # shellcheck disable=SC2086
  cmake --build --preset "$preset" -j "$jobs" --target $MUGSHOT_TARGETS
else
  cmake --build --preset "$preset" -j "$jobs"
fi
# With MUGSHOT_DATA_REQUIRED set (CI), a skipped test fails the run unless
# it is an explicit opt-in (a sweep that runs only when asked for): ctest
# counts a skip as a pass, and a run whose real-data guards all skipped
# would otherwise be green.
opt_in_skips='^(KitchenRecognitionTest\.DescriptorOptionSweep)$'
if [ -n "${MUGSHOT_DATA_REQUIRED:-}" ] && [ "${MUGSHOT_DATA_REQUIRED}" != 0 ]; then
  log="$(mktemp)"
  trap 'rm -f "$log"' EXIT
  ctest --preset "$preset" "$@" 2>&1 | tee "$log"
  rc=${PIPESTATUS[0]}
  [ "$rc" -eq 0 ] || exit "$rc"
  skipped="$(sed -n 's/^[[:space:]]*[0-9]* - \(.*\) (Skipped)$/\1/p' "$log" |
             grep -Ev "$opt_in_skips" || true)"
  if [ -n "$skipped" ]; then
    echo "FAIL: tests skipped while MUGSHOT_DATA_REQUIRED is set:" >&2
    echo "$skipped" >&2
    exit 1
  fi
else
  ctest --preset "$preset" "$@"
fi
