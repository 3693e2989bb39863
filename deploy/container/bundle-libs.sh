#!/usr/bin/env bash
# Copies the shared libraries the given binaries load (their whole ldd
# closure) into OUTDIR, so that the runtime image carries exactly what
# mugshotd and mugshot need instead of the Debian packages that own them
# (libpcl-io1.13 alone depends on VTK, Qt, GDAL, ...: 649 MB of packages
# against ~170 MB of libraries actually loaded).
#
#   deploy/container/bundle-libs.sh OUTDIR BIN...
#
# The glibc family (libc, libm, libdl, librt, libpthread, libresolv, the
# loader) stays the base image's: both stages start FROM the same base, so
# the versions match. Everything else is copied under its soname; the
# runtime stage puts OUTDIR on the loader path (ld.so.conf.d) and the image
# build runs both binaries once, so a library missed here fails the build.
# Fails when ldd cannot resolve a library.
set -euo pipefail
out="$1"; shift
[ $# -gt 0 ] || { echo "usage: $0 OUTDIR BIN..." >&2; exit 2; }
mkdir -p "$out"
declare -A seen=()
for bin in "$@"; do
  while read -r name arrow path _; do
    [ "$arrow" = "=>" ] || continue
    if [ "$path" = "not" ]; then
      echo "bundle-libs: $bin: $name not found" >&2
      exit 1
    fi
    case "$name" in
      libc.so.*|libm.so.*|libdl.so.*|librt.so.*|libpthread.so.*|libresolv.so.*|ld-linux*) continue ;;
    esac
    [ -n "${seen[$name]:-}" ] && continue
    seen[$name]=1
    cp -L "$path" "$out/$name"
  done < <(ldd "$bin")
done
chmod 0644 "$out"/*
echo "bundle-libs: ${#seen[@]} libraries, $(du -sh "$out" | cut -f1) in $out"
