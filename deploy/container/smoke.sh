#!/usr/bin/env bash
# Container smoke test (CI stage, docs/DEPLOY.md): builds the image, runs it
# as Kubernetes would (read-only root, no capabilities, database on a named
# volume, port published on loopback only), then from OUTSIDE the container
# with the host-built CLI checks Health, AddView, Classify and List, restarts
# the container and checks that the database survived. The container and
# the volume are removed on every exit path.
#
#   deploy/container/smoke.sh [CLI]        CLI defaults to build/client/cli/mugshot
#
# Env: MUGSHOT_IMAGE (default localhost/mugshot:smoke), MUGSHOT_SMOKE_PORT
# (default: a free port), MUGSHOT_SMOKE_NO_BUILD=1 (test an existing image),
# CCACHE_DIR (default ~/.cache/ccache, mounted into the build stage),
# MUGSHOT_BUILD_ISOLATION (e.g. chroot, passed to podman build --isolation).
set -euo pipefail
cd "$(dirname "$0")/../.."
repo="$(pwd)"

CLI="$(readlink -f "${1:-build/client/cli/mugshot}")"
IMAGE="${MUGSHOT_IMAGE:-localhost/mugshot:smoke}"
NAME="mugshot-smoke-$$"
VOLUME="mugshot-smoke-data-$$"
CCACHE_HOST="${CCACHE_DIR:-$HOME/.cache/ccache}"
tmp="$(mktemp -d /tmp/mugshot-smoke.XXXXXX)"

start=$(date +%s)
step_start=$start
step() {
  local now; now=$(date +%s)
  if [ -n "${step_name:-}" ]; then
    echo "=== smoke: ${step_name}: $(( now - step_start ))s"
  fi
  step_name="$1"; step_start=$now
  echo "=== smoke: $1 ..."
}
fail() { echo "smoke: FAIL: $*" >&2; exit 1; }

cleanup() {
  local rc=$?
  if [ $rc -ne 0 ] && podman container exists "$NAME" 2>/dev/null; then
    echo "--- container log (last 40 lines)" >&2
    podman logs --tail 40 "$NAME" >&2 || true
  fi
  podman rm -f -t 5 "$NAME" >/dev/null 2>&1 || true
  podman volume rm -f "$VOLUME" >/dev/null 2>&1 || true
  rm -rf "$tmp"
  echo "=== smoke: $([ $rc -eq 0 ] && echo PASSED || echo FAILED) in $(( $(date +%s) - start ))s"
  exit $rc
}
trap cleanup EXIT
trap 'exit 130' INT TERM

[ -x "$CLI" ] || fail "no CLI at $CLI (build it: ninja -C build mugshot, or pass a path)"
PORT="${MUGSHOT_SMOKE_PORT:-$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')}"
# The CLI takes --timeout once: callers that want another deadline use "$CLI".
mug() { "$CLI" --server "127.0.0.1:$PORT" --timeout 60 "$@"; }
probe() { "$CLI" --server "127.0.0.1:$PORT" --timeout 2 health; }

wait_healthy() {
  local i
  for i in $(seq 1 60); do
    if probe >/dev/null 2>&1; then return 0; fi
    podman container exists "$NAME" && [ "$(podman inspect -f '{{.State.Running}}' "$NAME")" = true ] \
      || fail "container is not running"
    sleep 1
  done
  fail "no SERVING health answer on 127.0.0.1:$PORT within 60s"
}

step "podman setup and base image"
./deploy/container/setup-podman.sh >/dev/null
# Without a registry the base comes from debootstrap (cached tarball).
podman image exists debian:bookworm-slim || ./deploy/container/make-base.sh

if [ "${MUGSHOT_SMOKE_NO_BUILD:-0}" != 1 ]; then
  step "image build ($IMAGE)"
  mkdir -p "$CCACHE_HOST"
  # --jobs 2: independent stages may build side by side.
  build_args=(--format docker --jobs 2 -v "$CCACHE_HOST:/ccache" -f deploy/Containerfile -t "$IMAGE")
  if [ -n "${MUGSHOT_BUILD_ISOLATION:-}" ]; then build_args+=(--isolation "$MUGSHOT_BUILD_ISOLATION"); fi
  podman build "${build_args[@]}" . > "$tmp/build.log" 2>&1 \
    || { tail -60 "$tmp/build.log" >&2; fail "podman build"; }
  grep -E 'bundle-libs:' "$tmp/build.log" || true
fi
size=$(podman image inspect -f '{{.Size}}' "$IMAGE")
echo "[figure] image size: $(( size / 1000000 )) MB ($IMAGE)"
[ "$(podman image inspect -f '{{.Config.User}}' "$IMAGE")" = "10001:10001" ] \
  || fail "image does not run as 10001:10001"

step "synthetic views (host CLI)"
"$CLI" synth --objects box bottle --views 3 --seed 7 "$tmp/views" >/dev/null
# frame -> label from the manifest; views 1-2 of each object train, 3 tests.
python3 - "$tmp/views/manifest.json" > "$tmp/labels" <<'PY'
import json, sys
m = json.load(open(sys.argv[1]))
for f in m["frames"]:
    labels = [o["label"] for o in f["objects"] if not o["distractor"]]
    print(f["file"], labels[0])
PY
[ "$(wc -l < "$tmp/labels")" -eq 6 ] || fail "synth wrote $(wc -l < "$tmp/labels") frames, want 6"

step "container start"
podman volume create "$VOLUME" >/dev/null
# Without systemd, podman says it cannot schedule the HEALTHCHECK timer;
# harmless here: the check is run explicitly below.
podman run -d --name "$NAME" \
  --read-only --tmpfs /tmp --cap-drop ALL --security-opt no-new-privileges \
  -v "$VOLUME:/data" -p "127.0.0.1:$PORT:50051" "$IMAGE" >/dev/null
wait_healthy
mug health
podman healthcheck run "$NAME" || fail "the image's HEALTHCHECK failed"

step "AddView"
declare -A train=() test=()
while read -r file label; do
  if [ -z "${train[$label]:-}" ] || [ "$(wc -w <<<"${train[$label]}")" -lt 2 ]; then
    train[$label]="${train[$label]:-} $tmp/views/$file"
  else
    test[$label]="$tmp/views/$file"
  fi
done < "$tmp/labels"
for label in "${!train[@]}"; do
  # shellcheck disable=SC2086  # two file names
  mug add-view --object "$label" ${train[$label]}
done

classify_all() {
  local label got
  for label in "${!test[@]}"; do
    got=$(mug classify --json --disable-unknown "${test[$label]}" |
          python3 -c 'import json,sys; d=json.loads(sys.stdin.readline()); print(d["objects"][0]["label"] if d.get("objects") else "")')
    echo "classify ${test[$label]##*/}: $got (want $label)"
    [ "$got" = "$label" ] || fail "classified a held-out '$label' view as '$got'"
  done
}
step "Classify"
classify_all

list_summary() {
  mug list --json | python3 -c '
import json, sys
d = json.load(sys.stdin)
print(" ".join("%s=%d" % (o["name"], o["view_count"]) for o in sorted(d["objects"], key=lambda o: o["name"])))'
}
step "List"
before=$(list_summary)
echo "list: $before"
[ "$before" = "bottle=2 box=2" ] || fail "list is '$before', want 'bottle=2 box=2'"

step "restart (database on the volume survives)"
podman restart -t 15 "$NAME" >/dev/null
wait_healthy
after=$(list_summary)
echo "list after restart: $after"
[ "$after" = "$before" ] || fail "list after restart is '$after', was '$before'"
classify_all

step "cleanup"
