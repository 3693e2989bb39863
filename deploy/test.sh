#!/usr/bin/env bash
# Builds mugshot and runs every test with CTest.
#   deploy/test.sh            the default RelWithDebInfo build (build/)
#   deploy/test.sh asan       ASan+UBSan build (build-asan/)
#   deploy/test.sh tsan       TSan build (build-tsan/)
# Extra arguments after the preset go to ctest (e.g. -R Wire, -L integration).
# MUGSHOT_TARGETS="a b" builds only those targets (then pass a matching -R).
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
ctest --preset "$preset" "$@"
