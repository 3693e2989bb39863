#!/usr/bin/env bash
# Makes podman usable on this kind of machine (docs/DEPLOY.md, "Building
# without a registry"): installs podman, buildah, runc and debootstrap from
# Debian, and writes /etc/containers/containers.conf with runc and explicit
# ulimits, because crun and podman's default rlimits fail inside the
# sandbox CI runs in. Idempotent: a second run changes nothing and does not
# touch the network. Run as root.
set -euo pipefail

PACKAGES=(podman buildah runc debootstrap)
CONF=/etc/containers/containers.conf

if [ "$(id -u)" -ne 0 ]; then
  echo "setup-podman: run as root (rootless podman is not set up here)" >&2
  exit 1
fi

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup-podman: installing ${missing[*]}"
  apt-get update -q
  DEBIAN_FRONTEND=noninteractive apt-get install -y -q "${missing[@]}"
fi

# The marker line lets us tell our file from one an admin wrote: we never
# overwrite a foreign containers.conf, we only say what it lacks.
MARKER="# written by mugshot deploy/container/setup-podman.sh"
WANT="$(cat <<CONF_EOF
$MARKER
[containers]
default_ulimits = [
  "nofile=20000:20000",
  "nproc=4096:4096",
]

[engine]
runtime = "runc"
CONF_EOF
)"

mkdir -p "$(dirname "$CONF")"
if [ -f "$CONF" ] && ! grep -qF "$MARKER" "$CONF"; then
  if grep -q '^runtime *= *"runc"' "$CONF" && grep -q 'nofile=' "$CONF"; then
    echo "setup-podman: $CONF (not ours) already sets runc and ulimits"
  else
    echo "setup-podman: $CONF exists and is not ours; make sure it has" >&2
    echo "$WANT" >&2
    exit 1
  fi
elif [ "$(cat "$CONF" 2>/dev/null)" != "$WANT" ]; then
  echo "$WANT" > "$CONF"
  echo "setup-podman: wrote $CONF"
else
  echo "setup-podman: $CONF up to date"
fi

podman --version
