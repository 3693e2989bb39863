#!/usr/bin/env bash
# Builds mugshot and runs every test with CTest.
#   deploy/test.sh            the default RelWithDebInfo build (build/)
#   deploy/test.sh asan       ASan+UBSan build (build-asan/)
#   deploy/test.sh tsan       TSan build (build-tsan/)
# Extra arguments after the preset go to ctest (e.g. -R wire).
set -euo pipefail
cd "$(dirname "$0")/.."
preset="${1:-default}"
shift || true

export CCACHE_DIR="${CCACHE_DIR:-$HOME/.cache/ccache}"
export CCACHE_MAXSIZE="${CCACHE_MAXSIZE:-5G}"
jobs="$(nproc)"

cmake --preset "$preset" >/dev/null
cmake --build --preset "$preset" -j "$jobs"
ctest --preset "$preset" "$@"
