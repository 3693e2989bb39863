#!/usr/bin/env bash
# The main job, end to end: build, start mugshotd on its embedded default
# SQLite database, synthesise the paper's seven confusable objects with the
# virtual RGB-D sensor, train the server on one seed, classify another, and
# print the confusion matrices (mugshot eval).
#
# The database is the server's default (<data dir>/mugshot/mugshot.db);
# XDG_DATA_HOME is pointed at out/demo/ so the demo never touches your own
# model database. MUGSHOT_DEMO_VIEWS sets the views per object (default 10).
set -euo pipefail
cd "$(dirname "$0")/.."
root="$PWD"
out="$root/out/demo"

export CCACHE_DIR="${CCACHE_DIR:-$HOME/.cache/ccache}"
cmake --preset default >/dev/null
cmake --build --preset default -j "$(nproc)" --target mugshotd mugshot

mkdir -p "$out"
export XDG_DATA_HOME="$out/xdg"
rm -rf "$XDG_DATA_HOME"
port="${MUGSHOT_DEMO_PORT:-50051}"
export MUGSHOT_SERVER="127.0.0.1:$port"
mugshot="$root/build/client/cli/mugshot"

"$root/build/server/mugshotd" --listen "127.0.0.1:$port" >"$out/mugshotd.log" 2>&1 &
server_pid=$!
trap 'kill -TERM $server_pid 2>/dev/null || true; wait $server_pid 2>/dev/null || true' EXIT
for _ in $(seq 100); do
  "$mugshot" health >/dev/null 2>&1 && break
  sleep 0.1
done
"$mugshot" health

views="${MUGSHOT_DEMO_VIEWS:-10}"
echo "== synthesising the paper's seven objects: $views views each, train seed 7, test seed 8"
"$mugshot" synth --objects paper --views "$views" --seed 7 --overwrite "$out/train"
"$mugshot" synth --objects paper --views "$views" --seed 8 --overwrite "$out/test"

echo "== training on $out/train and classifying $out/test"
"$mugshot" eval --train "$out/train" --test "$out/test" --reset \
  --title "mugshot demo: paper objects, train seed 7, test seed 8" \
  --report "$out/report"
echo "== objects in the database"
"$mugshot" list
echo "== report: $out/report/report.md (confusion heatmaps: $out/report/*.svg)"
