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
root="$PWD"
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
data="${MUGSHOT_DATA_DIR:-$root/../shared/data}"
work="${MUGSHOT_EVAL_WORK:-$root/out/evaluate}"
mkdir -p "$work" docs/evaluation
mugshot="$root/build/client/cli/mugshot"
mugshotd="$root/build/server/mugshotd"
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

{
  echo "# Evaluation"
  echo
  echo "Generated by \`deploy/evaluate.sh --views $views\` on $(date -u +%Y-%m-%d)"
  echo "($(nproc) cores). Each section is the report \`mugshot eval\` wrote; the"
  echo "exact command is in docs/evaluation/<scenario>/COMMAND. Data: synthetic"
  echo "sets from \`mugshot synth\` (the virtual Kinect-class sensor),"
  echo "../shared/data/vfh-kitchen (real clusters from PCL's VFH tutorial; 12"
  echo "objects and \`box/\`, the box that stands beside them in two clusters)"
  echo "and ../shared/data/wrgbd (5 apples and 3 balls of the Washington RGB-D"
  echo "Object Dataset, real Kinect crops at two camera elevations) and"
  echo "../shared/data/mosd (the 45 learn frames of the Object Segmentation"
  echo "Database, real Kinect tabletop frames with per-point ground truth). The"
  echo "mOSD frame pictures (png links) are written by the command, not committed."
  if ls docs/evaluation/wrgbd-*/report.json >/dev/null 2>&1; then
    echo
    echo "---"
    echo
    echo "## Real look-alikes (wrgbd), summary"
    echo
    echo "Leave-sequence-out: trained on one camera elevation (sequence 1 about"
    echo "30 degrees above the turntable, 4 about 60), tested on the other, so"
    echo "the figures measure generalisation to a new viewpoint. wrgbd-sides"
    echo "trains on both elevations but only the first half of each turntable"
    echo "turn, and tests on the other half: sides never seen, under lighting"
    echo "the training saw. Every threshold comes from the training views."
    echo "Full reports below."
    echo
    python3 - docs/evaluation/wrgbd-*/report.json <<'PY'
import json, sys, os
print("| run | vfh | vfh+geometry | vfh+geometry+color | known as unknown | unknowns rejected | ECE | PCL's VFH 1-NN | RGB histogram 1-NN |")
print("|---|---|---|---|---|---|---|---|---|")
for path in sys.argv[1:]:
    r = json.load(open(path))
    name = os.path.basename(os.path.dirname(path))
    held = set(r.get("holdout", []))
    cells = []
    for st in ("vfh", "vfh+geometry", "vfh+geometry+color"):
        s = r["settings"].get(st + "/chi2")
        cells.append("%.2f%%" % (100 * s["known_accuracy"]) if s else "-")
    full = r["settings"].get("vfh+geometry+color/chi2", {})
    conf = full.get("confusion", {})
    known = sum(sum(row.values()) for t, row in conf.items() if t not in held)
    ku = sum(row.get("unknown", 0) for t, row in conf.items() if t not in held)
    unk = "%.2f%% (%d)" % (100 * full["unknown_rate"], full["unknown_total"]) if full.get("unknown_total") else "-"
    base = {b["method"].split(" ")[0]: b for b in r.get("baselines", [])}
    def b(k):
        return "%.2f%%" % (100 * base[k]["accuracy"]) if k in base else "-"
    print("| %s | %s | %.2f%% | %s | %.3f | %s | %s |" % (
        name, " | ".join(cells), 100.0 * ku / max(known, 1), unk,
        full.get("ece", 0), b("PCL's"), b("RGB")))
PY
    echo
    echo "vfh, vfh+geometry, vfh+geometry+color: share of the known objects' views"
    echo "recognised; the baselines never answer unknown (their accuracy counts"
    echo "held-out objects as wrong)."
  fi
  if ls docs/evaluation/shift-*/report.json >/dev/null 2>&1; then
    echo
    echo "---"
    echo
    echo "## Sensor shift (summary)"
    echo
    echo "Trained on the paper set rendered by the default (Kinect v1-like) sensor"
    echo "model, seed 7; tested on seed 11 rendered by another sensor model"
    echo "(\`mugshot synth --sensor\`, core/sim/include/mugshot/sim/sensor.h) or from"
    echo "farther away. The noise-adaptive segmentation was developed looking at"
    echo "seed-8 sets of these sensors. Seed 11 is no longer unseen: its reports"
    echo "showed mugs seen from steeply above split in two, and the halves rule's"
    echo "coincident-silhouette test (2026-12-18) was then developed on seeds 21-23"
    echo "of the noisy and d435 sensors and the seed-8 and seed-9 sets below"
    echo "(core/src/scene_refine.h)."
    echo "Full reports below."
    echo
    python3 - docs/evaluation/shift-*/report.json <<'PY'
import json, sys, os
print("| test set | vfh | vfh+geometry | vfh+geometry+color | missed objects |")
print("|---|---|---|---|---|")
for path in sys.argv[1:]:
    r = json.load(open(path))
    name = os.path.basename(os.path.dirname(path))
    cells = []
    for st in ("vfh", "vfh+geometry", "vfh+geometry+color"):
        s = r["settings"].get(st + "/chi2")
        cells.append("%.2f%%" % (100 * s["mean_recognition"]) if s else "-")
    full = r["settings"].get("vfh+geometry+color/chi2", {})
    conf = full.get("confusion", {})
    missed = sum(row.get("(missed)", 0) for row in conf.values())
    total = sum(sum(row.values()) for row in conf.values())
    print("| %s | %s | %d / %d |" % (name, " | ".join(cells), missed, total))
PY
  fi
  for s in mosd paper kitchen multi unknown "${shifts[@]}" "${wrgbds[@]}"; do
    [ -f "docs/evaluation/$s/report.md" ] || continue
    echo
    echo "---"
    echo
    echo "Command: \`$(cat "docs/evaluation/$s/COMMAND")\`"
    echo
    sed -e "s#](confusion_#](evaluation/$s/confusion_#" -e "s#](frames/#](evaluation/$s/frames/#" -e 's/^## /### /' -e 's/^# /## /' \
      "docs/evaluation/$s/report.md"
  done
} > docs/EVALUATION.md
echo "wrote docs/EVALUATION.md"
if [ ${#missed[@]} -gt 0 ]; then
  echo "evaluate: bars missed in: ${missed[*]} (see each report's checks)" >&2
  exit 3
fi
