#!/usr/bin/env bash
# CI regression guard for the evaluation (issue 4) on a small synthetic set.
# The bars sit just below what the current code reaches on this set (paper
# mean 0.964, 3 objects/scene 1.00, unknown 1.00 with known 0.925; see
# docs/EVALUATION.md for the full runs); they are not the issue's targets.
# Steps:
# synthesise a training set (seed 101) and a test set (seed 202), start the
# real mugshotd on a temporary SQLite file, run `mugshot eval` and let its
# --check bars decide. Usage: eval_small.sh MUGSHOTD MUGSHOT SCENARIO
set -euo pipefail
# Skips (exit 77) when the sensor data is missing, or fails when
# MUGSHOT_DATA_REQUIRED is set (CI: a run that skipped every real-data guard
# must not pass).
require_data() {
  [ -d "$1" ] && return 0
  if [ -n "${MUGSHOT_DATA_REQUIRED:-}" ] && [ "${MUGSHOT_DATA_REQUIRED}" != 0 ]; then
    echo "FAIL: sensor data not found: $1 (MUGSHOT_DATA_REQUIRED is set)"; exit 1
  fi
  echo "SKIP: sensor data not found: $1"; exit 77
}
mugshotd="$1"; mugshot="$2"; scenario="$3"
views="${MUGSHOT_EVAL_VIEWS:-8}"
work="$(mktemp -d "${TMPDIR:-/tmp}/mugshot-eval.XXXXXX")"
trap 'kill -TERM ${pid:-0} 2>/dev/null || true; wait ${pid:-0} 2>/dev/null || true; rm -rf "$work"' EXIT

"$mugshotd" --db "$work/models.db" --listen 127.0.0.1:0 >"$work/server.out" 2>"$work/server.err" &
pid=$!
for _ in $(seq 200); do
  port="$(sed -n 's/.*listening on 127\.0\.0\.1:\([0-9]*\).*/\1/p' "$work/server.out" | head -1)"
  [ -n "$port" ] && break
  sleep 0.05
done
[ -n "${port:-}" ] || { echo "mugshotd did not start"; cat "$work/server.err"; exit 1; }
export MUGSHOT_SERVER="127.0.0.1:$port"

case "$scenario" in
  paper)
    "$mugshot" synth --objects paper --views "$views" --seed 101 "$work/train"
    "$mugshot" synth --objects paper --views "$views" --seed 202 "$work/test"
    "$mugshot" eval --train "$work/train" --test "$work/test" --metrics chi2 \
      --report "$work/report" \
      --check "mean:vfh+geometry+color>=0.95" --check order
    ;;
  multi)
    "$mugshot" synth --objects paper --views "$views" --seed 101 "$work/train"
    "$mugshot" synth --objects paper --objects-per-scene 3 --scenes "$views" --seed 303 "$work/test"
    "$mugshot" eval --train "$work/train" --test "$work/test" --metrics chi2 \
      --stages vfh+geometry+color --report "$work/report" \
      --check "vfh+geometry+color>=0.95"
    ;;
  unknown)
    "$mugshot" synth --objects paper --views "$views" --seed 101 "$work/train"
    "$mugshot" synth --objects paper --views "$views" --seed 202 "$work/test"
    "$mugshot" eval --train "$work/train" --test "$work/test" --metrics chi2 \
      --stages vfh+geometry+color --holdout teddy_bear --holdout cow_mug \
      --report "$work/report" --check "unknown>=0.95" --check "known>=0.90"
    ;;
  far)
    # Tested 1.4-2.0 m away (trained at the usual 0.6-1.4 m): small far
    # objects are the first to be lost by segmentation (a table that
    # "supports" nothing, so the floor wins) or split in two halves. 0.9643
    # here at bb75bee, 0.9286 before the halves rule, 0.8393 before the
    # sampled support estimate was fixed.
    "$mugshot" synth --objects paper --views "$views" --seed 101 "$work/train"
    "$mugshot" synth --objects paper --views "$views" --seed 404 \
      --camera-distance 1.4,2.0 "$work/test"
    "$mugshot" eval --train "$work/train" --test "$work/test" --metrics chi2 \
      --stages vfh+geometry+color --report "$work/report" \
      --check "vfh+geometry+color>=${MUGSHOT_EVAL_FAR_BAR:-0.92}"
    ;;
  wrgbd)
    # Real look-alikes (issue 19): the Washington RGB-D apples and balls,
    # trained on the whole 30-degree sequence, tested on every 10th frame
    # of the 60-degree one, as masked clusters with the plane their crops
    # show, rejection on (0.867 here at 4083eab). The bars sit below what the code reaches on this subset
    # (docs/EVALUATION.md has the full protocol); they are a regression
    # guard, not the issue's targets. The training sequence stays whole: a
    # thinned one is no longer a sequence of near copies (view_folds.h).
    data="${MUGSHOT_DATA_DIR:-$(dirname "$0")/../../../shared/data}/wrgbd"
    require_data "$data"
    "$mugshot" eval --train "$data" --train-views '_1_[0-9]+_crop' \
      --test "$data" --test-views '_4_[0-9]*1_crop' --kind cluster \
      --metrics chi2 --stages vfh+geometry+color --unknown on \
      --report "$work/report" \
      --check "vfh+geometry+color>=${MUGSHOT_EVAL_WRGBD_BAR:-0.82}" \
      --check "known>=${MUGSHOT_EVAL_WRGBD_BAR:-0.82}"
    ;;
  mosd)
    # Real tabletop clutter (issue 22): the 6 mOSD learn frames of mosd/
    # (two boxes apart, stacked boxes, occluded boxes, five cylinders,
    # mixed clutter), segmented by the server, beside PCL's Euclidean
    # clusters and LCCP in the same run. All 16 objects are covered here at
    # IoU >= 0.5, mean IoU 0.96; the bars (15 of 16, 0.9) are a regression
    # guard with room for one object lost to a change elsewhere.
    # Classify needs an object in the database: any view does.
    data="${MUGSHOT_DATA_DIR:-$(dirname "$0")/../../../shared/data}/mosd"
    require_data "$data"
    "$mugshot" synth --objects paper --views 1 --seed 101 "$work/train"
    "$mugshot" add-view --object any "$work/train/frame_000000.pcd"
    "$mugshot" eval --segmentation --test "$data" \
      --test-views '^learn(0|10|17|25|33|40)\.pcd$' --report "$work/report" \
      --check "coverage>=${MUGSHOT_EVAL_MOSD_BAR:-0.93}" \
      --check "miou>=0.9" --check baseline
    ;;
  *) echo "unknown scenario $scenario"; exit 2 ;;
esac
