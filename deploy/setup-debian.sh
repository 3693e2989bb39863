#!/usr/bin/env bash
# Installs every Debian 12 (bookworm) package mugshot needs to build, test
# and run. Idempotent: when everything is present it changes nothing and
# does not touch the network. Run as root, or as a user with sudo.
#
#   deploy/setup-debian.sh              build, test and run mugshot
#   deploy/setup-debian.sh --container  also podman, buildah, runc and
#                                       debootstrap for the image
#                                       (deploy/container/setup-podman.sh)
set -euo pipefail

container=0
for arg in "$@"; do
  case "$arg" in
    --container) container=1 ;;
    *) echo "usage: $0 [--container]" >&2; exit 2 ;;
  esac
done

# What building mugshotd and the CLI needs is shared with the image's build
# stage (deploy/Containerfile): deploy/packages/build.txt.
mapfile -t BUILD_PACKAGES < <(sed 's/#.*//' "$(dirname "$0")/packages/build.txt" | tr -s ' \t' '\n' | sed '/^$/d')
PACKAGES=(
  "${BUILD_PACKAGES[@]}"
  git clang-format clang-tidy
  clang-14 libclang-rt-14-dev  # libFuzzer + sanitizer runtimes (deploy/fuzz.sh)
  sqlite3
  # tests and benchmarks
  libgtest-dev libgmock-dev libbenchmark-dev
  python3 python3-grpcio python3-grpc-tools python3-numpy
  python3-yaml  # tests/deploy/validate_manifests.py
  openssl  # CLI: tests/integration/access_test.cc makes its certificates
)

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

# --container: podman buildah runc debootstrap, installed with their
# recommends, and containers.conf (runc, ulimits) for this sandbox.
configure_podman() {
  if [ "$container" -eq 1 ]; then
    $SUDO "$(dirname "$0")/container/setup-podman.sh"
  fi
}

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi

if [ ${#missing[@]} -eq 0 ]; then
  echo "setup-debian: all ${#PACKAGES[@]} packages already installed"
  configure_podman
  exit 0
fi

echo "setup-debian: installing ${missing[*]}"
$SUDO apt-get update -q
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
configure_podman
