#!/usr/bin/env bash
# Regenerates docs/EVALUATION.md and docs/evaluation/<scenario>/ with
# `mugshot eval` against a fresh mugshotd. Every figure in those files comes
# from this script; nothing is typed by hand.
#   deploy/evaluate.sh [--views N] [SCENARIO...]
# Scenarios: paper (train seed 7, test seed 8), kitchen (leave-one-view-out
# on ../shared/data/vfh-kitchen), multi (3 objects per scene), unknown (two
# objects held out), and the sensor-shift scenarios shift-noisy, shift-qvga,
# shift-d435, shift-far (trained on the Kinect-like paper set, tested on
# another camera model or farther away; `shift` = all four), and the real
# look-alikes of ../shared/data/wrgbd leave-sequence-out (`wrgbd` = all):
# wrgbd-1-4 / wrgbd-4-1 (train on the 30- or 60-degree sequence, test on
# the other, masked clusters, unknown rejection on; ball_3 has no 60-degree
# sequence, so in 4-1 it is an object the server never saw),
# wrgbd-1-4-off / wrgbd-4-1-off (the same with rejection off),
# wrgbd-unknown (apple_1 and ball_1, the first of each kind, never
# uploaded), wrgbd-scene-1-4 (the whole crop sent, the server segments)
# and wrgbd-sides (both sequences, trained on the first half of each turn
# and tested on the other half);
# mosd: the segmentation of the 45 labelled mOSD learn frames (mosd/ and
# mosd/more/) beside PCL's segmenters (the per-frame pictures stay in
# docs/evaluation/mosd/frames/, not committed: they show the data).
# Default: all. MUGSHOT_DATA_DIR overrides the data path. Each scenario has
# bars (the `bars` table below) that its figures must keep: a missed one
# still writes the docs, and the script then exits 3 naming the scenarios.
set -euo pipefail
cd "$(dirname "$0")/.."
views=40
if [ "${1:-}" = "--views" ]; then views="$2"; shift 2; fi
scenarios=("$@")
[ ${#scenarios[@]} -gt 0 ] || scenarios=(paper kitchen multi unknown shift wrgbd mosd)
shifts=(shift-noisy shift-qvga shift-d435 shift-far)
wrgbds=(wrgbd-1-4 wrgbd-4-1 wrgbd-1-4-off wrgbd-4-1-off wrgbd-unknown wrgbd-scene-1-4
        wrgbd-sides)
expanded=()
for s in "${scenarios[@]}"; do
  case "$s" in
    shift) expanded+=("${shifts[@]}") ;;
    wrgbd) expanded+=("${wrgbds[@]}") ;;
    *) expanded+=("$s") ;;
  esac
done
scenarios=("${expanded[@]}")
# Relative to the repository (the script runs from its root), so that the
# commands and reports it writes name the same paths on every machine.
data="${MUGSHOT_DATA_DIR:-../shared/data}"
work="${MUGSHOT_EVAL_WORK:-out/evaluate}"
mkdir -p "$work" docs/evaluation
mugshot="build/client/cli/mugshot"
mugshotd="build/server/mugshotd"
[ -x "$mugshot" ] && [ -x "$mugshotd" ] || {
  echo "build first: cmake --preset default && cmake --build --preset default" >&2; exit 2; }

start_server() {
  rm -f "$work/models.db"*
  "$mugshotd" --db "$work/models.db" --listen 127.0.0.1:0 >"$work/server.out" 2>"$work/server.err" &
  pid=$!
  for _ in $(seq 200); do
    port="$(sed -n 's/.*listening on 127\.0\.0\.1:\([0-9]*\).*/\1/p' "$work/server.out" | head -1)"
    [ -n "$port" ] && break
    sleep 0.05
  done
  export MUGSHOT_SERVER="127.0.0.1:$port"
}
stop_server() { kill -TERM "$pid"; wait "$pid" || true; }
trap 'kill -TERM ${pid:-0} 2>/dev/null || true' EXIT

synth() {  # synth NAME ARGS...
  local name="$1"; shift
  [ -f "$work/$name/manifest.json" ] || "$mugshot" synth "$@" --overwrite "$work/$name"
}

# The bars each full-size figure must keep (a regression guard, just below
# what the code reaches; eval_small.sh guards a subset in CI). A missed bar
# still writes its report, and the run then exits 3 naming it.
declare -A bars=(
  [paper]="vfh+geometry+color>=0.99"
  [kitchen]="vfh+geometry+color>=0.98"
  [multi]="vfh+geometry+color>=0.97"
  [unknown]="unknown>=0.95 known>=0.99"
  [shift-noisy]="vfh+geometry+color>=0.95"
  [shift-qvga]="vfh+geometry+color>=0.97"
  [shift-d435]="vfh+geometry+color>=0.93"
  [shift-far]="vfh+geometry+color>=0.97"
  [wrgbd-1-4]="known>=0.84"
  [wrgbd-4-1]="known>=0.79"
  [wrgbd-1-4-off]="known>=0.85"
  [wrgbd-4-1-off]="known>=0.83"
  [wrgbd-unknown]="known>=0.80"
  [wrgbd-scene-1-4]="known>=0.57"
  [wrgbd-sides]="known>=0.94"
  [mosd]="coverage>=0.97 miou>=0.93"
)
missed=()
pre=()
for s in "${scenarios[@]}"; do
  out="docs/evaluation/$s"
  case "$s" in
    paper)
      synth paper-train --objects paper --views "$views" --seed 7
      synth paper-test --objects paper --views "$views" --seed 8
      cmd=(eval --train "$work/paper-train" --test "$work/paper-test"
           --title "Paper objects: train seed 7, test seed 8, $views views each")
      ;;
    kitchen)
      cmd=(eval --leave-one-out --test "$data/vfh-kitchen"
           --title "vfh-kitchen (real stereo clusters), leave-one-view-out")
      ;;
    multi)
      synth paper-train --objects paper --views "$views" --seed 7
      synth multi-test --objects paper --objects-per-scene 3 --scenes "$views" --seed 9
      cmd=(eval --train "$work/paper-train" --test "$work/multi-test" --metrics chi2
           --title "Three paper objects per scene (seed 9), scored per object")
      ;;
    unknown)
      synth paper-train --objects paper --views "$views" --seed 7
      synth paper-test --objects paper --views "$views" --seed 8
      cmd=(eval --train "$work/paper-train" --test "$work/paper-test" --metrics chi2
           --stages vfh+geometry+color --holdout teddy_bear,cow_mug
           --title "Unknown objects: teddy_bear and cow_mug never uploaded")
      ;;
    shift-far)
      synth paper-train --objects paper --views "$views" --seed 7
      synth shift-far-test --objects paper --views "$views" --seed 11 --camera-distance 1.4,2.0
      cmd=(eval --train "$work/paper-train" --test "$work/shift-far-test" --metrics chi2
           --title "Sensor shift: trained at 0.6-1.4 m, tested at 1.4-2.0 m")
      ;;
    shift-*)
      sensor="${s#shift-}"
      synth paper-train --objects paper --views "$views" --seed 7
      synth "$s-test" --objects paper --views "$views" --seed 11 --sensor "$sensor"
      cmd=(eval --train "$work/paper-train" --test "$work/$s-test" --metrics chi2
           --title "Sensor shift: trained on the kinect sensor, tested on $sensor")
      ;;
    wrgbd-*)
      # wrgbd-<train>-<test>[-off], wrgbd-unknown, wrgbd-scene-<train>-<test>
      kind=cluster unknown=on extra=() tr=1 te=4
      trv="" tev=""
      case "$s" in
        wrgbd-unknown) extra=(--holdout apple_1,ball_1) ;;
        wrgbd-sides) tr=both te=both
           trv="_[14]_([1-9]|[1-9][0-9])_crop" tev="_[14]_[12][0-9][0-9]_crop" ;;
        wrgbd-scene-*) kind=scene; tr="${s#wrgbd-scene-}"; te="${tr#*-}"; tr="${tr%%-*}" ;;
        *) rest="${s#wrgbd-}"; tr="${rest%%-*}"; rest="${rest#*-}"; te="${rest%%-*}"
           [ "${rest#*-}" = off ] && unknown=off ;;
      esac
      title="wrgbd (real Kinect look-alikes): train on sequence $tr, test on sequence $te"
      [ "$kind" = scene ] && title="$title, the whole crop sent (the server segments it)"
      [ "$unknown" = off ] && title="$title, unknown rejection off"
      [ "$s" = wrgbd-unknown ] && title="$title, apple_1 and ball_1 never uploaded"
      [ "$s" = wrgbd-sides ] && title="wrgbd (real Kinect look-alikes): trained on both sequences, frames 1-96 of each turn; tested on frames 101-206, the other sides"
      cmd=(eval --train "$data/wrgbd" --train-views "${trv:-_${tr}_[0-9]+_crop}"
           --test "$data/wrgbd" --test-views "${tev:-_${te}_[0-9]+_crop}" --kind "$kind"
           --metrics chi2 --unknown "$unknown" "${extra[@]}" --title "$title")
      ;;
    mosd)
      # Classify needs an object in the database; which one does not matter.
      synth paper-train --objects paper --views "$views" --seed 7
      pre=(add-view --object any "$work/paper-train/frame_000000.pcd")
      cmd=(eval --segmentation --test "$data/mosd"
           --title "mOSD learn (real Kinect tabletop clutter), all 45 frames: segmentation")
      ;;
    *) echo "unknown scenario $s" >&2; exit 2 ;;
  esac
  start_server
  if [ ${#pre[@]} -gt 0 ]; then "$mugshot" "${pre[@]}" >/dev/null; fi
  pre=()
  checks=()
  for b in ${bars[$s]:-}; do checks+=(--check "$b"); done
  rc=0
  "$mugshot" --timeout 120 "${cmd[@]}" "${checks[@]}" --report "$out" >/dev/null || rc=$?
  [ "$rc" -eq 0 ] || [ "$rc" -eq 3 ] || exit "$rc"
  [ "$rc" -eq 0 ] || missed+=("$s")
  stop_server
  { printf 'mugshot'; printf ' %q' "${cmd[@]}" "${checks[@]}" --report "$out"; printf '\n'; } > "$out/COMMAND"
done

python3 deploy/evaluation_doc.py "$views" "$(date -u +%Y-%m-%d)" > docs/EVALUATION.md
echo "wrote docs/EVALUATION.md"
if [ ${#missed[@]} -gt 0 ]; then
  echo "evaluate: bars missed in: ${missed[*]} (see each report's checks)" >&2
  exit 3
fi
