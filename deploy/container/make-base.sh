#!/usr/bin/env bash
# Builds the base image deploy/Containerfile starts FROM without a registry:
# debootstrap --variant=minbase bookworm from the Debian mirror apt already
# uses, trimmed like the official slim image, imported into podman as
# localhost/debian:bookworm-slim (which `FROM debian:bookworm-slim` then
# resolves to locally). The rootfs tarball is cached, so a rerun with the
# image gone only re-imports it (seconds); with the image present it does
# nothing.
#
#   deploy/container/make-base.sh [--force] [--mirror URL]
#
# Env: MUGSHOT_CACHE (default /var/cache/mugshot), MUGSHOT_BASE_IMAGE
# (default localhost/debian:bookworm-slim). Run as root.
set -euo pipefail

CACHE="${MUGSHOT_CACHE:-/var/cache/mugshot}"
IMAGE="${MUGSHOT_BASE_IMAGE:-localhost/debian:bookworm-slim}"
SUITE=bookworm
TARBALL="$CACHE/debian-$SUITE-minbase.tar"
force=0
mirror=""
while [ $# -gt 0 ]; do
  case "$1" in
    --force) force=1 ;;
    --mirror) mirror="$2"; shift ;;
    *) echo "usage: $0 [--force] [--mirror URL]" >&2; exit 2 ;;
  esac
  shift
done

if [ "$(id -u)" -ne 0 ]; then
  echo "make-base: run as root (debootstrap and podman import need it)" >&2
  exit 1
fi

# The first mirror apt uses for the main suite (not -security/-updates),
# from deb822 .sources files or one-line sources.list entries.
find_mirror() {
  local f
  for f in /etc/apt/sources.list.d/*.sources; do
    [ -f "$f" ] || continue
    # Per stanza: remember URIs, print them once Suites names the suite.
    awk -v suite="$SUITE" '
      /^[[:space:]]*#/ { next }
      /^[[:space:]]*$/ { uris = ""; suites = ""; next }
      tolower($1) == "uris:" { uris = $2 }
      tolower($1) == "suites:" { for (i = 2; i <= NF; i++) if ($i == suite) suites = 1 }
      uris != "" && suites { print uris; exit }
    ' "$f"
  done
  for f in /etc/apt/sources.list /etc/apt/sources.list.d/*.list; do
    [ -f "$f" ] || continue
    awk -v suite="$SUITE" '
      $1 == "deb" {
        i = 2
        if ($i ~ /^\[/) { while ($i !~ /\]$/) i++; i++ }
        if ($(i + 1) == suite) { print $i; exit }
      }' "$f"
  done
}

if [ "$force" -eq 0 ] && podman image exists "$IMAGE"; then
  echo "make-base: $IMAGE already present (--force rebuilds)"
  exit 0
fi

mkdir -p "$CACHE"
if [ "$force" -eq 1 ] || [ ! -s "$TARBALL" ]; then
  for p in debootstrap podman; do
    command -v "$p" >/dev/null || { echo "make-base: $p missing (deploy/container/setup-podman.sh)" >&2; exit 1; }
  done
  if [ -z "$mirror" ]; then mirror="$(find_mirror | head -n1)"; fi
  if [ -z "$mirror" ]; then
    echo "make-base: no $SUITE mirror in /etc/apt/sources.list*; pass --mirror URL" >&2
    exit 1
  fi
  rootfs="$(mktemp -d "$CACHE/rootfs.XXXXXX")"
  trap 'rm -rf "$rootfs"' EXIT
  echo "make-base: debootstrap --variant=minbase $SUITE from $mirror"
  debootstrap --variant=minbase "$SUITE" "$rootfs" "$mirror"

  # What the official slim image does: no docs, man pages or locales from
  # later installs, no recommends, no cached package lists in the layer.
  cat > "$rootfs/etc/dpkg/dpkg.cfg.d/docker" <<'DPKG'
path-exclude /usr/share/doc/*
path-include /usr/share/doc/*/copyright
path-exclude /usr/share/man/*
path-exclude /usr/share/info/*
path-exclude /usr/share/locale/*
path-exclude /usr/share/lintian/*
DPKG
  cat > "$rootfs/etc/apt/apt.conf.d/docker-slim" <<'APT'
APT::Install-Recommends "false";
APT::Install-Suggests "false";
Acquire::Languages "none";
APT
  echo "deb $mirror $SUITE main" > "$rootfs/etc/apt/sources.list"
  rm -rf "$rootfs"/var/lib/apt/lists/* "$rootfs"/var/cache/apt/*.bin \
         "$rootfs"/var/cache/apt/archives/*.deb \
         "$rootfs"/usr/share/doc/* "$rootfs"/usr/share/man/* \
         "$rootfs"/usr/share/info/* "$rootfs"/var/log/*.log
  # Keep the man section folders: postinst scripts (openjdk's, pulled in by
  # libpcl-dev -> VTK) register alternatives there and fail without them.
  mkdir -p "$rootfs"/usr/share/man/man{1..8}
  : > "$rootfs/etc/machine-id"
  tar --numeric-owner -C "$rootfs" -cf "$TARBALL.tmp" .
  mv "$TARBALL.tmp" "$TARBALL"
  rm -rf "$rootfs"
  trap - EXIT
fi

echo "make-base: importing $TARBALL as $IMAGE"
podman import --change 'CMD ["/bin/bash"]' "$TARBALL" "$IMAGE" >/dev/null
podman image ls "$IMAGE"
