#!/usr/bin/env bash
# Prints the Debian packages that own the shared libraries the given
# binaries link directly (ELF NEEDED, resolved with ldd, owner by dpkg -S).
# apt pulls in their own dependencies, so this is the minimal list to name.
#
#   deploy/container/runtime-deps.sh BIN...                 print the list
#   deploy/container/runtime-deps.sh --check FILE BIN...    fail if FILE
#                                   (deploy/packages/runtime.txt) lacks one
#
# The Containerfile's build stage runs --check, so a new library dependency
# breaks the image build instead of the container at start-up.
set -euo pipefail

check=""
if [ "${1:-}" = "--check" ]; then check="$2"; shift 2; fi
[ $# -gt 0 ] || { echo "usage: $0 [--check FILE] BIN..." >&2; exit 2; }

pkgs=()
for bin in "$@"; do
  # ldd prints "libfoo.so.1 => /path (addr)"; keep only the NEEDED names so
  # that libraries pulled in by other libraries stay apt's business.
  needed="$(objdump -p "$bin" | awk '/NEEDED/ {print $2}')"
  while read -r name path _; do
    [ -n "$path" ] || continue
    grep -qxF "$name" <<<"$needed" || continue
    real="$(readlink -f "$path")"
    # usrmerge: dpkg may know the file under /lib rather than /usr/lib.
    owner="$(dpkg -S "$real" 2>/dev/null || dpkg -S "${real#/usr}" 2>/dev/null || true)"
    if [ -z "$owner" ]; then
      echo "runtime-deps: no package owns $real (needed by $bin)" >&2
      exit 1
    fi
    pkgs+=("${owner%%:*}")
  done < <(ldd "$bin" | awk '$2 == "=>" {print $1, $3}')
done
mapfile -t pkgs < <(printf '%s\n' "${pkgs[@]}" | sort -u)

if [ -z "$check" ]; then
  printf '%s\n' "${pkgs[@]}"
  exit 0
fi
listed="$(sed 's/#.*//' "$check" | tr -s ' \t' '\n' | sed '/^$/d' | sort -u)"
missing="$(comm -23 <(printf '%s\n' "${pkgs[@]}") <(echo "$listed"))"
if [ -n "$missing" ]; then
  echo "runtime-deps: $check lacks: $(echo $missing)" >&2
  exit 1
fi
echo "runtime-deps: $check covers the ${#pkgs[@]} packages the binaries link"
